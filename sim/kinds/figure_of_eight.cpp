// The figure of eight (paper section 5.1): a room with rings to fly through
// in the order of a closed path shaped like an 8. A ring is passed when the
// drone's step crosses its disc, either way; the next ring is lit; a run ends
// only when its time is up. Metrics: time between rings, positional error
// from the closed polyline through the ring centres.
#include <algorithm>
#include <array>
#include <cmath>
#include <nlohmann/json.hpp>

#include "sim/metrics.hpp"
#include "sim/scenario_reader.hpp"
#include "sim/scenario_rules.hpp"

namespace crowddrone::sim::kinds {

namespace {

const Ring& ring_at(const Scenario& s, std::size_t path_index) {
  return s.rings[static_cast<std::size_t>(s.path[path_index])];
}

std::vector<Vec2> ring_path(const Scenario& s) {
  std::vector<Vec2> points;
  points.reserve(s.path.size());
  for (int i : s.path) points.push_back(s.rings[static_cast<std::size_t>(i)].centre.xy());
  return points;
}

// The path index of the ring a drone at the scenario's start is heading to:
// the end of the nearest path segment that runs the way it faces (the
// shipped drone starts between rings 1 and 2, facing ring 2).
std::size_t first_ring(const Scenario& s) {
  if (s.path.empty()) return 0;
  const std::vector<Vec2> pts = ring_path(s);
  const Vec2 facing{std::cos(s.start_yaw_rad), std::sin(s.start_yaw_rad)};
  std::size_t best = 0;
  double best_d = 1e300;
  for (std::size_t i = 0; i < pts.size(); ++i) {
    const Vec2 a = pts[i], b = pts[(i + 1) % pts.size()];
    if (dot(b - a, facing) <= 0) continue;
    const double d = distance_to_segment(s.start, a, b);
    if (d < best_d) {
      best_d = d;
      best = (i + 1) % pts.size();
    }
  }
  return best;
}

class FigureOfEight final : public ScenarioRules {
 public:
  std::string_view kind() const override { return "figure-of-eight"; }

  void load(const ScenarioReader& r, Scenario& s) const override {
    const nlohmann::json& j = r.root();
    const nlohmann::json& room = r.at(j, "", "room");
    s.interior = r.rect(room, "room", "interior");
    s.wall_height_m = r.positive(room, "room", "wall_height");
    const nlohmann::json& ring = r.at(j, "", "ring");
    s.ring_radius_m = r.positive(ring, "ring", "major_radius");
    s.ring_tube_m = r.positive(ring, "ring", "tube_radius");
    const nlohmann::json& rings = r.array(j, "", "rings", 1);
    for (std::size_t i = 0; i < rings.size(); ++i) {
      const std::string p = "rings[" + std::to_string(i) + "]";
      const nlohmann::json& id = r.at(rings[i], p, "id");
      if (!id.is_number_integer()) r.fail(p + ".id", "expected an integer");
      s.rings.push_back(
          {id.get<int>(),
           {r.number(rings[i], p, "x"), r.number(rings[i], p, "y"), r.number(rings[i], p, "z")},
           r.number(rings[i], p, "yaw")});
    }
    const nlohmann::json& path = r.array(j, "", "path", 2);
    for (std::size_t i = 0; i < path.size(); ++i) {
      const std::string p = "path[" + std::to_string(i) + "]";
      if (!path[i].is_number_integer()) r.fail(p, "expected a ring id");
      const int id = path[i].get<int>();
      int found = -1;
      for (std::size_t k = 0; k < s.rings.size(); ++k)
        if (s.rings[k].id == id) found = static_cast<int>(k);
      if (found < 0) r.fail(p, "no ring has id " + std::to_string(id));
      s.path.push_back(found);
    }
  }

  void start(const Scenario& s, Progress& p) const override { p.next_ring = first_ring(s); }

  void step(const Scenario& s, Progress& p, Vec3 before, Vec3 after,
            StepEffects& effects) const override {
    if (s.path.empty()) return;
    // Passed when the step's segment crosses the next ring's disc, either way.
    const Ring& ring = ring_at(s, p.next_ring);
    const Vec2 n = ring.normal();
    const double s0 = dot(before.xy() - ring.centre.xy(), n);
    const double s1 = dot(after.xy() - ring.centre.xy(), n);
    if ((s0 < 0) != (s1 < 0) && s0 != s1) {
      const double k = s0 / (s0 - s1);
      const Vec3 q{before.x + k * (after.x - before.x), before.y + k * (after.y - before.y),
                   before.z + k * (after.z - before.z)};
      const double off = std::hypot(q.x - ring.centre.x, q.y - ring.centre.y, q.z - ring.centre.z);
      if (off <= s.ring_radius_m) {
        ++p.rings_passed;
        effects.emit(
            EventKind::ring_passed, ring.id,
            nlohmann::json{{"path_index", p.next_ring}, {"passed", p.rings_passed}}.dump());
        p.next_ring = (p.next_ring + 1) % s.path.size();
      }
    }
  }

  bool finished(const Scenario& /*s*/, const Progress& /*p*/) const override { return false; }

  Vec2 pursuit_target(const Scenario& s, const Progress& p, Vec2 drone,
                      double lookahead_m) const override {
    // Follow the path segment that leads to the next ring (so the crossing
    // in the middle of the eight never confuses the two loops), and never aim
    // past that ring before it has been flown through.
    const std::size_t n = s.path.size();
    const std::size_t to = p.next_ring;
    const Vec2 a = ring_at(s, (to + n - 1) % n).centre.xy();
    const Vec2 b = ring_at(s, to).centre.xy();
    double along = 0;
    distance_to_segment(drone, a, b, &along);
    const double length = norm(b - a);
    const double ahead = std::min(1.0, along + (length > 0 ? lookahead_m / length : 1.0));
    return a + ahead * (b - a);
  }

  double distance_to_target_m(const Scenario& s, const Progress& p, Vec2 drone) const override {
    return norm(ring_at(s, p.next_ring).centre.xy() - drone);
  }

  std::optional<int> next_ring_id(const Scenario& s, const Progress& p) const override {
    if (s.path.empty()) return std::nullopt;
    return ring_at(s, p.next_ring).id;
  }

  std::vector<Vec2> optimal_path(const Scenario& s) const override { return ring_path(s); }
  bool optimal_path_closed() const override { return true; }

  bool metric_applies(std::string_view key) const override {
    return key == "time_between_rings_s" || key == "positional_error_m";
  }

  std::string completion(std::span<const Metrics> runs) const override {
    int rings = 0;
    for (const Metrics& m : runs) rings += m.rings_passed;
    return std::to_string(rings) + " rings";
  }
  std::optional<double> completion_share(std::span<const Metrics> /*runs*/) const override {
    return std::nullopt;  // a run flies the loop until its time is up
  }
  std::span<const std::string_view> sweep_metrics() const override {
    static constexpr std::array<std::string_view, 2> keys = {"positional_error_m",
                                                             "time_between_rings_s"};
    return keys;
  }
  double map_px_per_m() const override { return 40; }

  void scene(const Scenario& s, const Progress& p, SceneItems& out) const override {
    for (std::size_t i = 0; i < s.rings.size(); ++i) {
      const Ring& ring = s.rings[i];
      const bool next =
          !s.path.empty() && static_cast<std::size_t>(s.path[p.next_ring % s.path.size()]) == i;
      out.hoops.push_back(
          {ring.centre, ring.yaw_rad, s.ring_radius_m, s.ring_tube_m, ring.id, next});
    }
  }
};

}  // namespace

const ScenarioRules& figure_of_eight() {
  static const FigureOfEight rules;
  return rules;
}

}  // namespace crowddrone::sim::kinds
