#include "sim/scenario.hpp"

#include <algorithm>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "sim/scenario_reader.hpp"
#include "sim/scenario_rules.hpp"

namespace crowddrone::sim {

Scenario load_scenario(const std::filesystem::path& file) {
  std::ifstream in(file);
  if (!in) throw ScenarioError(file.string() + ": cannot open the scenario file");
  std::stringstream text;
  text << in.rdbuf();
  const nlohmann::json j = nlohmann::json::parse(text.str(), nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) throw ScenarioError(file.string() + ": not valid JSON");
  const ScenarioReader r(file.string(), j);
  if (!j.is_object()) r.fail("", "expected a JSON object");

  Scenario s;
  const nlohmann::json& name = r.at(j, "", "name");
  if (!name.is_string()) r.fail("name", "expected a string");
  s.name = name.get<std::string>();
  const nlohmann::json& kind = r.at(j, "", "kind");
  const ScenarioRules* rules = nullptr;
  if (kind.is_string()) {
    for (const ScenarioRules* k : scenario_kinds())
      if (k->kind() == kind.get<std::string>()) rules = k;
  }
  if (rules == nullptr) {
    std::string valid;
    for (const ScenarioRules* k : scenario_kinds())
      valid += (valid.empty() ? "\"" : " or \"") + std::string(k->kind()) + "\"";
    r.fail("kind", "expected " + valid);
  }
  s.kind = std::string(rules->kind());

  const nlohmann::json& start = r.at(j, "", "drone_start");
  s.start = {r.number(start, "drone_start", "x"), r.number(start, "drone_start", "y")};
  s.start_yaw_rad = r.number(start, "drone_start", "yaw");
  if (auto g = start.find("on_ground"); g != start.end()) {
    if (!g->is_boolean()) r.fail("drone_start.on_ground", "expected true or false");
    s.start_on_ground = g->get<bool>();
  }
  s.altitude_m = r.positive(j, "", "flight_altitude");

  rules->load(r, s);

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

std::vector<std::string> scenario_names(const std::filesystem::path& config_dir) {
  std::vector<std::string> names;
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator(config_dir / "scenarios", ec))
    if (e.is_regular_file() && e.path().extension() == ".json")
      names.push_back(e.path().stem().string());
  std::sort(names.begin(), names.end());
  return names;
}

const ScenarioRules& Scenario::rules() const { return rules_for(kind); }

std::vector<Vec2> Scenario::optimal_path() const { return rules().optimal_path(*this); }

bool Scenario::optimal_path_closed() const { return rules().optimal_path_closed(); }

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

}  // namespace crowddrone::sim
