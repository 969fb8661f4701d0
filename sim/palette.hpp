// Colours of the scene (linear 0..1 RGB), shared by the onboard camera and the
// top-down map; tests probe for them.
#pragma once

namespace crowddrone::sim::palette {

struct Rgb {
  float r, g, b;
};
inline constexpr Rgb walls[4] = {{0.70f, 0.18f, 0.16f},   // -x: brick red
                                 {0.18f, 0.30f, 0.78f},   // +x: blue
                                 {0.86f, 0.78f, 0.45f},   // -y: sand
                                 {0.16f, 0.62f, 0.60f}};  // +y: teal
inline constexpr Rgb ring{0.95f, 0.50f, 0.08f};           // orange
inline constexpr Rgb next_ring{0.10f, 0.95f, 0.15f};      // lit green, as in the original
inline constexpr Rgb dbp_wall{0.72f, 0.16f, 0.74f};       // magenta
inline constexpr Rgb goal{1.00f, 0.84f, 0.05f};           // gold
inline constexpr Rgb trigger_band{238 / 255.0f, 232 / 255.0f, 226 / 255.0f};  // map only
inline constexpr Rgb floor{0.52f, 0.52f, 0.50f};
inline constexpr Rgb grid{0.30f, 0.30f, 0.30f};
inline constexpr Rgb sky{0.78f, 0.86f, 0.95f};

}  // namespace crowddrone::sim::palette
