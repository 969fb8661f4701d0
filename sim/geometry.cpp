#include "sim/geometry.hpp"

#include <limits>

namespace crowddrone::sim {

double distance_to_polyline(Vec2 p, const std::vector<Vec2>& points, bool closed) {
  if (points.empty()) return std::numeric_limits<double>::quiet_NaN();
  if (points.size() == 1) return norm(p - points[0]);
  double best = std::numeric_limits<double>::infinity();
  const std::size_t n = points.size();
  for (std::size_t i = 0; i + 1 < n + (closed ? 1 : 0); ++i)
    best = std::fmin(best, distance_to_segment(p, points[i], points[(i + 1) % n]));
  return best;
}

}  // namespace crowddrone::sim
