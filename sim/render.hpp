// The onboard camera: draws a scenario from the drone's forward camera.
//
// A Renderer owns an off-screen GL context and must be created, used and
// destroyed on one thread (the render thread). The GL drawing in
// scene_renderer.cpp needs only a current core-profile context; the context
// itself comes from gl_context_osmesa.cpp, the one file to change for EGL.
#pragma once

#include <cstdint>
#include <memory>
#include <stdexcept>
#include <vector>

#include "sim/palette.hpp"
#include "sim/scenario.hpp"

namespace crowddrone::sim {

struct RenderError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

/// A picture, rows top first, 3 bytes a pixel in B, G, R order (OpenCV's).
struct Image {
  int width = 0;
  int height = 0;
  std::vector<std::uint8_t> bgr;
};

/// Where the camera is and where it looks (yaw only: the onboard camera is
/// stabilised, so a tilting drone does not rock the workers' view).
struct CameraPose {
  Vec3 eye_m;
  double yaw_rad = 0;
};

/// The camera on a drone at `position`, facing `yaw`: a few centimetres ahead of its centre.
CameraPose onboard_camera(Vec3 position_m, double yaw_rad);

struct CameraSettings {
  int width = 640;
  int height = 480;
  double hfov_deg = 90;
};

class Renderer {
 public:
  virtual ~Renderer() = default;
  /// Draws the scenario as `progress` has it (next ring lit, DBP walls that
  /// have appeared) into `out`, resized once to the camera's size.
  virtual void render(const Scenario& scenario, const Progress& progress, const CameraPose& pose,
                      Image& out) = 0;
  virtual const CameraSettings& settings() const = 0;
};

/// An off-screen renderer (OSMesa, llvmpipe). Throws RenderError when no
/// context can be made or the settings are unusable.
std::unique_ptr<Renderer> make_renderer(const CameraSettings& settings = {});

}  // namespace crowddrone::sim
