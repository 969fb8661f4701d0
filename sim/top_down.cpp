#include "sim/top_down.hpp"

#include <opencv2/imgproc.hpp>
#include <string>

#include "sim/scenario_rules.hpp"

namespace crowddrone::sim {

namespace {
constexpr double margin_m = 1.0;

cv::Scalar bgr(palette::Rgb c) { return {c.b * 255.0, c.g * 255.0, c.r * 255.0}; }
}  // namespace

TopDownMap::TopDownMap(const Scenario& scenario, double px_per_m)
    : scenario_(scenario), px_per_m_(px_per_m) {
  const Rect& r = scenario.interior;
  x0_ = r.x0 - margin_m;
  y1_ = r.y1 + margin_m;
  width_ = static_cast<int>(std::lround((r.x1 - r.x0 + 2 * margin_m) * px_per_m));
  height_ = static_cast<int>(std::lround((r.y1 - r.y0 + 2 * margin_m) * px_per_m));
}

MapPixel TopDownMap::pixel_of(Vec2 p) const {
  return {static_cast<int>(std::lround((p.x - x0_) * px_per_m_)),
          static_cast<int>(std::lround((y1_ - p.y) * px_per_m_))};
}

void TopDownMap::draw(const Progress& progress, const std::vector<Vec2>& trail,
                      std::optional<DronePose> drone, Image& out) const {
  out.width = width_;
  out.height = height_;
  out.bgr.assign(static_cast<std::size_t>(width_) * height_ * 3, 0);
  cv::Mat m(height_, width_, CV_8UC3, out.bgr.data());
  m.setTo(cv::Scalar(238, 238, 236));
  auto px = [&](Vec2 p) {
    const MapPixel q = pixel_of(p);
    return cv::Point(q.x, q.y);
  };
  const Scenario& s = scenario_;
  const Rect& r = s.interior;

  // Floor grid every metre.
  for (double x = std::ceil(r.x0); x <= r.x1; x += 1)
    cv::line(m, px({x, r.y0}), px({x, r.y1}), cv::Scalar(215, 215, 212), 1);
  for (double y = std::ceil(r.y0); y <= r.y1; y += 1)
    cv::line(m, px({r.x0, y}), px({r.x1, y}), cv::Scalar(215, 215, 212), 1);

  // The four walls, each in its colour (-x, +x, -y, +y).
  const int wall_px = std::max(3, static_cast<int>(0.25 * px_per_m_));
  cv::line(m, px({r.x0, r.y0}), px({r.x0, r.y1}), bgr(palette::walls[0]), wall_px);
  cv::line(m, px({r.x1, r.y0}), px({r.x1, r.y1}), bgr(palette::walls[1]), wall_px);
  cv::line(m, px({r.x0, r.y0}), px({r.x1, r.y0}), bgr(palette::walls[2]), wall_px);
  cv::line(m, px({r.x0, r.y1}), px({r.x1, r.y1}), bgr(palette::walls[3]), wall_px);

  // What the scenario's kind adds: floor areas under the path, rings over it.
  SceneItems items;
  s.rules().scene(s, progress, items);
  for (const SceneItems::Area& area : items.areas) {
    const Rect& a = area.rect;
    cv::rectangle(m, px({a.x0, a.y1}), px({a.x1, a.y0}), bgr(area.colour), cv::FILLED);
    if (!area.label.empty())
      cv::putText(m, area.label, px({a.x0, a.y1 + 0.3}), cv::FONT_HERSHEY_SIMPLEX, 0.5,
                  cv::Scalar(40, 40, 40), 1, cv::LINE_AA);
  }

  // The optimal path, dashed.
  const std::vector<Vec2> path = s.optimal_path();
  const std::size_t segments = s.optimal_path_closed() ? path.size() : path.size() - 1;
  for (std::size_t i = 0; i < segments && path.size() > 1; ++i) {
    const Vec2 a = path[i], b = path[(i + 1) % path.size()];
    const double len = norm(b - a);
    for (double d = 0; d < len; d += 0.5) {
      const double e = std::min(len, d + 0.25);
      cv::line(m, px(a + (d / len) * (b - a)), px(a + (e / len) * (b - a)),
               cv::Scalar(150, 150, 150), 1, cv::LINE_AA);
    }
  }

  // Rings: the hoop seen from above is a bar across its flight direction.
  for (const SceneItems::Hoop& hoop : items.hoops) {
    const Vec2 along{std::cos(hoop.yaw_rad), std::sin(hoop.yaw_rad)};
    const Vec2 normal{-std::sin(hoop.yaw_rad), std::cos(hoop.yaw_rad)};
    const Vec2 c = hoop.centre.xy();
    cv::line(m, px(c - hoop.radius_m * along), px(c + hoop.radius_m * along),
             bgr(hoop.lit ? palette::next_ring : palette::ring), 4, cv::LINE_AA);
    const Vec2 label = c + 0.45 * normal + Vec2{-0.15, -0.1};
    cv::putText(m, std::to_string(hoop.label), px(label), cv::FONT_HERSHEY_SIMPLEX, 0.45,
                cv::Scalar(60, 60, 60), 1, cv::LINE_AA);
  }

  for (const Box& b : progress.walls)  // clipped to the corridor they stand in
    cv::rectangle(m, px({b.centre.x - b.size.x / 2, std::min(r.y1, b.centre.y + b.size.y / 2)}),
                  px({b.centre.x + b.size.x / 2, std::max(r.y0, b.centre.y - b.size.y / 2)}),
                  bgr(palette::dbp_wall), cv::FILLED);

  // The trail.
  for (std::size_t i = 1; i < trail.size(); ++i)
    cv::line(m, px(trail[i - 1]), px(trail[i]), cv::Scalar(200, 110, 30), 2, cv::LINE_AA);

  // The drone: a triangle pointing along its heading, centred on its position.
  if (drone) {
    const double L = 0.45;
    const Vec2 f{std::cos(drone->yaw_rad), std::sin(drone->yaw_rad)};
    const Vec2 l{-f.y, f.x};
    const Vec2 p = drone->position;
    const cv::Point tri[3] = {px(p + L * f), px(p - 0.6 * L * f + 0.6 * L * l),
                              px(p - 0.6 * L * f - 0.6 * L * l)};
    cv::fillConvexPoly(m, tri, 3, cv::Scalar(marker_bgr[0], marker_bgr[1], marker_bgr[2]),
                       cv::LINE_AA);
    cv::polylines(m, std::vector<cv::Point>(tri, tri + 3), true, cv::Scalar(30, 30, 30), 1,
                  cv::LINE_AA);
  }
}

}  // namespace crowddrone::sim
