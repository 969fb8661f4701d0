// The dynamic blocked path (paper section 5.1): a corridor to fly along to a
// goal. When the drone first enters a trigger band a wall of three sections
// appears ahead of it, the two nearest its y and one of the other two by the
// run's seeded coin, so the crowd must find the gap; reaching the goal region
// ends the run. Metric: reaction time to a wall; completion is reaching the goal.
#include "sim/kinds/dynamic_blocked_path.hpp"

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <optional>
#include <span>

#include "sim/metrics.hpp"
#include "sim/scenario_reader.hpp"
#include "sim/scenario_rules.hpp"

namespace crowddrone::sim {

std::vector<Box> wall_sections(const Scenario& s, const Trigger& t, double drone_y, int coin) {
  // Sections are numbered 0..3 from -y to +y; the rule of the original
  // ai_decorator.py keys on the middle centres (-3 and 3 in the shipped file).
  const auto& c = s.section_centres_y;
  int lo = 0;  // the lower of the two nearest sections
  if (drone_y >= c[2])
    lo = 2;
  else if (drone_y >= c[1])
    lo = 1;
  int extra = 0;  // one of the remaining two, by the seeded coin
  if (lo == 0)
    extra = coin == 0 ? 2 : 3;
  else if (lo == 1)
    extra = coin == 0 ? 0 : 3;
  else
    extra = coin == 0 ? 0 : 1;
  std::vector<Box> boxes;
  boxes.reserve(3);
  for (int i : {lo, lo + 1, extra}) {
    boxes.push_back(
        {{t.spawn_x_m, c[static_cast<std::size_t>(i)], s.section_size.z / 2}, s.section_size});
  }
  return boxes;
}

namespace kinds {

namespace {

// The trigger (if any) that a drone at x fires now, given what has fired.
std::optional<std::size_t> trigger_at(const Scenario& s, const std::vector<bool>& fired, double x) {
  for (std::size_t i = 0; i < s.triggers.size(); ++i)
    if (!fired[i] && x >= s.triggers[i].x0_m && x <= s.triggers[i].x1_m) return i;
  return std::nullopt;
}

// The point `dist` metres along an open polyline from its first point (its
// last point when the polyline is shorter).
Vec2 walk(const std::vector<Vec2>& pts, double dist) {
  for (std::size_t i = 0; i + 1 < pts.size(); ++i) {
    const double len = norm(pts[i + 1] - pts[i]);
    if (len >= dist) return pts[i] + (len > 0 ? dist / len : 0.0) * (pts[i + 1] - pts[i]);
    dist -= len;
  }
  return pts.back();
}

// The middle of the widest free interval of the corridor at a wall.
double gap_centre(const Scenario& s, const std::vector<Box>& walls, double wall_x, double drone_y) {
  std::vector<std::pair<double, double>> blocked;
  for (const Box& b : walls)
    if (std::abs(b.centre.x - wall_x) < 1e-9)
      blocked.emplace_back(b.centre.y - b.size.y / 2, b.centre.y + b.size.y / 2);
  std::sort(blocked.begin(), blocked.end());
  double best_width = -1, best = drone_y, y = s.interior.y0;
  auto consider = [&](double lo, double hi) {
    const double w = hi - lo;
    const double c = (lo + hi) / 2;
    if (w > best_width + 1e-9 ||
        (std::abs(w - best_width) <= 1e-9 && std::abs(c - drone_y) < std::abs(best - drone_y))) {
      best_width = w;
      best = c;
    }
  };
  for (auto [lo, hi] : blocked) {
    if (lo > y) consider(y, lo);
    y = std::max(y, hi);
  }
  if (y < s.interior.y1) consider(y, s.interior.y1);
  return best;
}

class DynamicBlockedPath final : public ScenarioRules {
 public:
  std::string_view kind() const override { return "dynamic-blocked-path"; }

  void load(const ScenarioReader& r, Scenario& s) const override {
    const nlohmann::json& j = r.root();
    const nlohmann::json& corridor = r.at(j, "", "corridor");
    s.interior = r.rect(corridor, "corridor", "interior");
    s.wall_height_m = r.positive(corridor, "corridor", "wall_height");
    const nlohmann::json& goal = r.at(j, "", "goal");
    s.goal = {r.number(goal, "goal", "x"), r.number(goal, "goal", "y")};
    s.goal_region = r.rect(goal, "goal", "region");
    const nlohmann::json& triggers = r.array(j, "", "triggers", 1);
    for (std::size_t i = 0; i < triggers.size(); ++i) {
      const std::string p = "triggers[" + std::to_string(i) + "]";
      auto [x0, x1] = r.range(triggers[i], p, "x");
      s.triggers.push_back({x0, x1, r.number(triggers[i], p, "spawn_x")});
    }
    const nlohmann::json& sections = r.at(j, "", "wall_sections");
    const nlohmann::json& centres = r.array(sections, "wall_sections", "centres_y", 4);
    if (centres.size() != 4) r.fail("wall_sections.centres_y", "expected 4 sections");
    for (std::size_t i = 0; i < centres.size(); ++i) {
      if (!centres[i].is_number())
        r.fail("wall_sections.centres_y[" + std::to_string(i) + "]", "expected a number");
      s.section_centres_y.push_back(centres[i].get<double>());
      if (i > 0 && !(s.section_centres_y[i] > s.section_centres_y[i - 1]))
        r.fail("wall_sections.centres_y", "expected increasing values");
    }
    s.section_size = {r.positive(sections, "wall_sections", "size_x"),
                      r.positive(sections, "wall_sections", "size_y"),
                      r.positive(sections, "wall_sections", "height")};
  }

  void start(const Scenario& s, Progress& p) const override {
    p.fired.assign(s.triggers.size(), false);
  }

  void step(const Scenario& s, Progress& p, Vec3 /*before*/, Vec3 after,
            StepEffects& effects) const override {
    if (p.fired.size() != s.triggers.size()) p.fired.resize(s.triggers.size(), false);
    while (auto fire = trigger_at(s, p.fired, after.x)) {
      const std::size_t i = *fire;
      const Trigger& trig = s.triggers[i];
      p.fired[i] = true;
      const int coin = effects.toss();
      nlohmann::json ys = nlohmann::json::array();
      for (const Box& b : wall_sections(s, trig, after.y, coin)) {
        effects.add_wall(b);
        p.walls.push_back(b);
        ys.push_back(event_number(b.centre.y));
      }
      effects.emit(EventKind::wall_spawned, static_cast<int>(i),
                   nlohmann::json{{"x", event_number(trig.spawn_x_m)}, {"sections_y", ys}}.dump());
    }
    if (!p.goal_reached && s.goal_region.contains(after.xy())) {
      p.goal_reached = true;
      effects.emit(EventKind::goal_reached, 0, "{}");
    }
  }

  bool finished(const Scenario& /*s*/, const Progress& p) const override { return p.goal_reached; }

  Vec2 pursuit_target(const Scenario& s, const Progress& p, Vec2 drone,
                      double lookahead_m) const override {
    // Through the gap of every wall ahead, then the goal.
    std::vector<Vec2> pts{drone};
    std::vector<double> done;
    for (const Box& b : p.walls) {
      const double x = b.centre.x;
      bool seen = false;
      for (double d : done) seen = seen || d == x;
      if (seen) continue;
      done.push_back(x);
      const double half = b.size.x / 2;
      if (drone.x > x + half + 0.5) continue;  // behind us
      const double y = gap_centre(s, p.walls, x, drone.y);
      if (drone.x < x - half - 1.0) pts.push_back({x - half - 1.0, y});
      pts.push_back({x + half + 1.0, y});
    }
    pts.push_back(s.goal);
    return walk(pts, lookahead_m);
  }

  // Along the nearest wall not yet passed, to its end on that side (the
  // course runs along +x: the left is +y): a point a metre short of the
  // wall's face, or level with the drone once it is closer.
  std::optional<Vec2> side_target(const Scenario& s, const Progress& p, Vec2 drone, bool left,
                                  double lookahead_m) const override {
    std::optional<double> face;
    for (const Box& b : p.walls) {
      const double x = b.centre.x - b.size.x / 2;
      if (drone.x < b.centre.x + b.size.x / 2 && (!face || x < *face)) face = x;
    }
    if (!face) return std::nullopt;
    const Vec2 end{std::min(drone.x, *face - 1.0),
                   left ? s.interior.y1 - 1.0 : s.interior.y0 + 1.0};
    return walk({drone, end}, lookahead_m);
  }

  double distance_to_target_m(const Scenario& s, const Progress& /*p*/, Vec2 drone) const override {
    return norm(s.goal - drone);
  }

  std::optional<int> next_ring_id(const Scenario& /*s*/, const Progress& /*p*/) const override {
    return std::nullopt;
  }

  std::vector<Vec2> optimal_path(const Scenario& s) const override { return {s.start, s.goal}; }
  bool optimal_path_closed() const override { return false; }

  // The positional error does not apply: the best path depends on where the walls appear.
  bool metric_applies(std::string_view key) const override { return key == "reaction_time_s"; }

  std::string completion(std::span<const Metrics> runs) const override {
    int goals = 0;
    for (const Metrics& m : runs) goals += m.goal_reached ? 1 : 0;
    return std::to_string(goals) + "/" + std::to_string(runs.size());
  }
  std::optional<double> completion_share(std::span<const Metrics> runs) const override {
    if (runs.empty()) return std::nullopt;
    int goals = 0;
    for (const Metrics& m : runs) goals += m.goal_reached ? 1 : 0;
    return static_cast<double>(goals) / static_cast<double>(runs.size());
  }
  std::span<const std::string_view> sweep_metrics() const override { return {}; }
  double map_px_per_m() const override { return 20; }

  void scene(const Scenario& s, const Progress& /*p*/, SceneItems& out) const override {
    const Rect& r = s.interior;
    for (const Trigger& t : s.triggers)
      out.areas.push_back({{t.x0_m, t.x1_m, r.y0, r.y1}, palette::trigger_band, "", false});
    out.areas.push_back({s.goal_region, palette::goal, "goal", true});
    out.posts.push_back({{{s.goal.x, s.goal.y, 1.0}, {0.3, 0.3, 2.0}}, palette::goal});
  }
};

}  // namespace

const ScenarioRules& dynamic_blocked_path() {
  static const DynamicBlockedPath rules;
  return rules;
}

}  // namespace kinds

}  // namespace crowddrone::sim
