// An off-screen OpenGL 3.3+ core-profile context with its own colour buffer.
// The only interface between the drawing code and the windowing library.
#pragma once

#include <cstdint>
#include <memory>

namespace crowddrone::sim {

class GlContext {
 public:
  virtual ~GlContext() = default;
  /// Makes the context current on the calling thread.
  virtual void make_current() = 0;
  /// The colour buffer after glFinish: RGBA, rows top first.
  virtual const std::uint8_t* pixels() const = 0;
};

/// Throws RenderError (render.hpp) when no context can be made.
std::unique_ptr<GlContext> make_gl_context(int width, int height);

}  // namespace crowddrone::sim
