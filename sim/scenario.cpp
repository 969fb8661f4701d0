#include "sim/scenario.hpp"

#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

namespace crowddrone::sim {

namespace {

using nlohmann::json;

// Reads typed fields and throws ScenarioError("FILE: field 'a.b[2]': ...").
class Reader {
 public:
  explicit Reader(std::string file) : file_(std::move(file)) {}

  [[noreturn]] void fail(const std::string& field, const std::string& what) const {
    throw ScenarioError(file_ + ": field '" + field + "': " + what);
  }
  const json& at(const json& obj, const std::string& path, const std::string& key) const {
    const std::string field = path.empty() ? key : path + "." + key;
    if (!obj.is_object()) fail(path, "expected an object");
    auto it = obj.find(key);
    if (it == obj.end()) fail(field, "missing");
    return *it;
  }
  double number(const json& obj, const std::string& path, const std::string& key) const {
    const json& v = at(obj, path, key);
    if (!v.is_number()) fail(join(path, key), "expected a number");
    const double d = v.get<double>();
    if (!std::isfinite(d)) fail(join(path, key), "expected a finite number");
    return d;
  }
  double positive(const json& obj, const std::string& path, const std::string& key) const {
    const double d = number(obj, path, key);
    if (d <= 0) fail(join(path, key), "expected a number > 0");
    return d;
  }
  const json& array(const json& obj, const std::string& path, const std::string& key,
                    std::size_t min_size) const {
    const json& v = at(obj, path, key);
    if (!v.is_array()) fail(join(path, key), "expected an array");
    if (v.size() < min_size)
      fail(join(path, key), "expected at least " + std::to_string(min_size) + " elements");
    return v;
  }
  /// A [lo, hi] pair with lo < hi.
  std::pair<double, double> range(const json& obj, const std::string& path,
                                  const std::string& key) const {
    const json& v = array(obj, path, key, 2);
    const std::string field = join(path, key);
    if (v.size() != 2 || !v[0].is_number() || !v[1].is_number())
      fail(field, "expected [low, high]");
    const double lo = v[0].get<double>(), hi = v[1].get<double>();
    if (!(lo < hi)) fail(field, "expected low < high");
    return {lo, hi};
  }
  Rect rect(const json& obj, const std::string& path, const std::string& key) const {
    const json& r = at(obj, path, key);
    const std::string p = join(path, key);
    auto [x0, x1] = range(r, p, "x");
    auto [y0, y1] = range(r, p, "y");
    return {x0, x1, y0, y1};
  }
  static std::string join(const std::string& path, const std::string& key) {
    return path.empty() ? key : path + "." + key;
  }

 private:
  std::string file_;
};

void load_figure_of_eight(const json& j, const Reader& r, Scenario& s) {
  const json& room = r.at(j, "", "room");
  s.interior = r.rect(room, "room", "interior");
  s.wall_height_m = r.positive(room, "room", "wall_height");
  const json& ring = r.at(j, "", "ring");
  s.ring_radius_m = r.positive(ring, "ring", "major_radius");
  s.ring_tube_m = r.positive(ring, "ring", "tube_radius");
  const json& rings = r.array(j, "", "rings", 1);
  for (std::size_t i = 0; i < rings.size(); ++i) {
    const std::string p = "rings[" + std::to_string(i) + "]";
    const json& id = r.at(rings[i], p, "id");
    if (!id.is_number_integer()) r.fail(p + ".id", "expected an integer");
    s.rings.push_back(
        {id.get<int>(),
         {r.number(rings[i], p, "x"), r.number(rings[i], p, "y"), r.number(rings[i], p, "z")},
         r.number(rings[i], p, "yaw")});
  }
  const json& path = r.array(j, "", "path", 2);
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

void load_blocked_path(const json& j, const Reader& r, Scenario& s) {
  const json& corridor = r.at(j, "", "corridor");
  s.interior = r.rect(corridor, "corridor", "interior");
  s.wall_height_m = r.positive(corridor, "corridor", "wall_height");
  const json& goal = r.at(j, "", "goal");
  s.goal = {r.number(goal, "goal", "x"), r.number(goal, "goal", "y")};
  s.goal_region = r.rect(goal, "goal", "region");
  const json& triggers = r.array(j, "", "triggers", 1);
  for (std::size_t i = 0; i < triggers.size(); ++i) {
    const std::string p = "triggers[" + std::to_string(i) + "]";
    auto [x0, x1] = r.range(triggers[i], p, "x");
    s.triggers.push_back({x0, x1, r.number(triggers[i], p, "spawn_x")});
  }
  const json& sections = r.at(j, "", "wall_sections");
  const json& centres = r.array(sections, "wall_sections", "centres_y", 4);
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

}  // namespace

Scenario load_scenario(const std::filesystem::path& file) {
  std::ifstream in(file);
  if (!in) throw ScenarioError(file.string() + ": cannot open the scenario file");
  std::stringstream text;
  text << in.rdbuf();
  const json j = json::parse(text.str(), nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) throw ScenarioError(file.string() + ": not valid JSON");
  const Reader r(file.string());
  if (!j.is_object()) r.fail("", "expected a JSON object");

  Scenario s;
  const json& name = r.at(j, "", "name");
  if (!name.is_string()) r.fail("name", "expected a string");
  s.name = name.get<std::string>();
  const json& kind = r.at(j, "", "kind");
  if (kind == "figure-of-eight")
    s.kind = ScenarioKind::figure_of_eight;
  else if (kind == "dynamic-blocked-path")
    s.kind = ScenarioKind::dynamic_blocked_path;
  else
    r.fail("kind", "expected \"figure-of-eight\" or \"dynamic-blocked-path\"");

  const json& start = r.at(j, "", "drone_start");
  s.start = {r.number(start, "drone_start", "x"), r.number(start, "drone_start", "y")};
  s.start_yaw_rad = r.number(start, "drone_start", "yaw");
  if (auto g = start.find("on_ground"); g != start.end()) {
    if (!g->is_boolean()) r.fail("drone_start.on_ground", "expected true or false");
    s.start_on_ground = g->get<bool>();
  }
  s.altitude_m = r.positive(j, "", "flight_altitude");

  if (s.kind == ScenarioKind::figure_of_eight)
    load_figure_of_eight(j, r, s);
  else
    load_blocked_path(j, r, s);

  if (!s.interior.contains(s.start)) r.fail("drone_start", "outside the interior");
  if (s.altitude_m >= s.wall_height_m) r.fail("flight_altitude", "not below the walls' height");
  return s;
}

Scenario find_scenario(const std::string& name_or_path, const std::filesystem::path& config_dir) {
  const bool is_path =
      name_or_path.find('/') != std::string::npos || name_or_path.ends_with(".json");
  return load_scenario(is_path ? std::filesystem::path(name_or_path)
                               : config_dir / "scenarios" / (name_or_path + ".json"));
}

std::vector<Vec2> Scenario::optimal_path() const {
  std::vector<Vec2> points;
  if (kind == ScenarioKind::figure_of_eight) {
    for (int i : path) points.push_back(rings[static_cast<std::size_t>(i)].centre.xy());
  } else {
    points = {start, goal};
  }
  return points;
}

std::vector<Box> Scenario::boundary_walls(double t) const {
  const double h = wall_height_m;
  const double w = interior.x1 - interior.x0 + 2 * t;
  const double d = interior.y1 - interior.y0 + 2 * t;
  const double cx = (interior.x0 + interior.x1) / 2, cy = (interior.y0 + interior.y1) / 2;
  return {
      {{interior.x0 - t / 2, cy, h / 2}, {t, d, h}},
      {{interior.x1 + t / 2, cy, h / 2}, {t, d, h}},
      {{cx, interior.y0 - t / 2, h / 2}, {w, t, h}},
      {{cx, interior.y1 + t / 2, h / 2}, {w, t, h}},
  };
}

std::vector<Box> Scenario::wall_sections(const Trigger& t, double drone_y, int coin) const {
  // Sections are numbered 0..3 from -y to +y; the rule of the original
  // ai_decorator.py keys on the middle centres (-3 and 3 in the shipped file).
  const auto& c = section_centres_y;
  int lo;  // the lower of the two nearest sections
  if (drone_y >= c[2])
    lo = 2;
  else if (drone_y >= c[1])
    lo = 1;
  else
    lo = 0;
  int extra;  // one of the remaining two, by the seeded coin
  if (lo == 0)
    extra = coin == 0 ? 2 : 3;
  else if (lo == 1)
    extra = coin == 0 ? 0 : 3;
  else
    extra = coin == 0 ? 0 : 1;
  std::vector<Box> boxes;
  for (int i : {lo, lo + 1, extra}) {
    boxes.push_back(
        {{t.spawn_x_m, c[static_cast<std::size_t>(i)], section_size.z / 2}, section_size});
  }
  return boxes;
}

}  // namespace crowddrone::sim
