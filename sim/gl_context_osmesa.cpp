// GlContext on OSMesa (Mesa's off-screen driver, llvmpipe). Mesa removed
// OSMesa in 25.1; moving to EGL on llvmpipe means replacing this file only.
#include <GL/osmesa.h>

#include <vector>

#include "sim/gl_context.hpp"
#include "sim/render.hpp"

namespace crowddrone::sim {

namespace {

class OsMesaContext final : public GlContext {
 public:
  OsMesaContext(int width, int height)
      : width_(width), height_(height), buffer_(static_cast<std::size_t>(width) * height * 4) {
    const int attribs[] = {OSMESA_FORMAT,
                           OSMESA_RGBA,
                           OSMESA_DEPTH_BITS,
                           24,
                           OSMESA_PROFILE,
                           OSMESA_CORE_PROFILE,
                           OSMESA_CONTEXT_MAJOR_VERSION,
                           3,
                           OSMESA_CONTEXT_MINOR_VERSION,
                           3,
                           0};
    context_.reset(OSMesaCreateContextAttribs(attribs, nullptr));
    if (!context_) throw RenderError("OSMesa: cannot create a GL 3.3 core-profile context");
    make_current();
    OSMesaPixelStore(OSMESA_Y_UP, 0);  // rows top first, as images are stored
  }

  void make_current() override {
    if (!OSMesaMakeCurrent(context_.get(), buffer_.data(), GL_UNSIGNED_BYTE, width_, height_))
      throw RenderError("OSMesa: cannot make the context current");
  }

  const std::uint8_t* pixels() const override { return buffer_.data(); }

 private:
  struct Destroy {
    void operator()(osmesa_context* c) const { OSMesaDestroyContext(c); }
  };
  int width_, height_;
  std::vector<std::uint8_t> buffer_;
  std::unique_ptr<osmesa_context, Destroy> context_;
};

}  // namespace

std::unique_ptr<GlContext> make_gl_context(int width, int height) {
  return std::make_unique<OsMesaContext>(width, height);
}

}  // namespace crowddrone::sim
