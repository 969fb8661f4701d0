// The top-down map for the dashboard and reports, drawn with OpenCV: walls
// in their colours, the optimal path, the drone's trail, the drone with its
// heading, walls that have appeared, and what the scenario's kind adds (its
// rules' scene: rings with their numbers, the next one lit; trigger bands
// and the goal), as the paper's Figure 2 shows them.
#pragma once

#include <optional>
#include <vector>

#include "sim/render.hpp"
#include "sim/scenario.hpp"

namespace crowddrone::sim {

struct MapPixel {
  int x = 0, y = 0;
};

class TopDownMap {
 public:
  /// `px_per_m` pixels per metre; the map covers the interior plus a 1 m margin.
  explicit TopDownMap(const Scenario& scenario, double px_per_m = 40.0);

  int width() const { return width_; }
  int height() const { return height_; }
  /// Where a world point lands (+x to the right, +y up).
  MapPixel pixel_of(Vec2 p) const;

  struct DronePose {
    Vec2 position;
    double yaw_rad = 0;
  };
  /// Draws the map into `out` (resized once).
  void draw(const Progress& progress, const std::vector<Vec2>& trail,
            std::optional<DronePose> drone, Image& out) const;

  /// The drone marker's fill colour (B, G, R), for tests.
  static constexpr std::uint8_t marker_bgr[3] = {20, 20, 230};

 private:
  const Scenario& scenario_;
  double px_per_m_;
  double x0_, y1_;  // world coordinates of the top-left corner
  int width_, height_;
};

}  // namespace crowddrone::sim
