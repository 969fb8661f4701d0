#include "sim/crowd_model.hpp"

#include <array>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>

namespace crowddrone::sim {

namespace {

using json = nlohmann::json;

// A field's getter and setter, for the table.
template <double HumanModel::*Field>
double get(const HumanModel& m) {
  return m.*Field;
}
template <double HumanModel::*Field>
void set(HumanModel& m, double v) {
  m.*Field = v;
}

constexpr std::string_view paper_rate =
    "paper, section 5: 'the mean crowd input rate is 40 votes per minute'; with spells of voting "
    "58% of the time, 0.58 x 60 / 0.87 = 40";
constexpr std::string_view paper_spells =
    "paper, section 5.3: 'on average, 4.4 votes from unique crowd members were received every d "
    "seconds' with 4 to 13 members: a member votes in a 2 s window with probability 0.58 x "
    "(1 - e^(-2/0.87)) = 0.52, so 8.5 members (the middle of 4..13) give 4.4";

const std::array<HumanParameter, 29> parameters = {{
    {"interval_mean_s", "s", 0.05, 60, paper_rate, get<&HumanModel::interval_mean_s>,
     set<&HumanModel::interval_mean_s>},
    {"interval_shape", "", 0.05, 20,
     "an assumption: 1 is the exponential's memoryless gap (the law's shape; unused by the "
     "exponential)",
     get<&HumanModel::interval_shape>, set<&HumanModel::interval_shape>},
    {"interval_min_s", "s", 0, 5, "an assumption: the shortest time between two key presses",
     get<&HumanModel::interval_min_s>, set<&HumanModel::interval_min_s>},
    {"reaction_median_s", "s", 0.01, 3,
     "an assumption: the paper reports no individual reaction times (its 1.2-1.6 s are the "
     "drone's, after aggregation); 0.7 s is a visual choice reaction plus a key press (and once "
     "the video's latency, which is now view_delay_s, on top of it)",
     get<&HumanModel::reaction_median_s>, set<&HumanModel::reaction_median_s>},
    {"reaction_sigma", "", 0, 3, "an assumption (a lognormal's typical spread of reaction times)",
     get<&HumanModel::reaction_sigma>, set<&HumanModel::reaction_sigma>},
    {"view_delay_s", "s", 0, 3,
     "measured: the age of the frames the worker page shows on the typical home line (RTT 80 ms, "
     "0.5% loss, 10/2 Mbit/s; netem/video-page-home, p50 62-73 ms; video_line.mjs 60-61 ms at the "
     "last byte). Before the video was paced to the line (the paper's MJPEG over the internet) it "
     "was 0.47-0.54 s there and 4.2-5.5 s on a poor line (docs/VIDEO.md)",
     get<&HumanModel::view_delay_s>, set<&HumanModel::view_delay_s>},
    {"view_delay_spread", "", 0, 3,
     "an assumption: members' lines alike (calibrate fits it from the pages' video_lag)",
     get<&HumanModel::view_delay_spread>, set<&HumanModel::view_delay_spread>},
    {"active_mean_s", "s", 0.5, 3600, paper_spells, get<&HumanModel::active_mean_s>,
     set<&HumanModel::active_mean_s>},
    {"pause_mean_s", "s", 0.1, 3600, paper_spells, get<&HumanModel::pause_mean_s>,
     set<&HumanModel::pause_mean_s>},
    {"leave_after_s", "s", 0.5, 36000,
     "an assumption: the paper's crowds came and went (480 members, up to 13 at once)",
     get<&HumanModel::leave_after_s>, set<&HumanModel::leave_after_s>},
    {"late_join_fraction", "", 0, 1, "an assumption, as leave_after_s",
     get<&HumanModel::late_join_fraction>, set<&HumanModel::late_join_fraction>},
    {"late_join_max_s", "s", 0, 36000, "an assumption, as leave_after_s",
     get<&HumanModel::late_join_max_s>, set<&HumanModel::late_join_max_s>},
    {"turn_tolerance_rad", "rad", 0.01, 3.1,
     "an assumption, from the original's simulated input: a turn when the heading error times "
     "U(1, 3) exceeds 0.8 rad, i.e. a tolerance of 0.8 / U(1, 3), median 0.4 rad",
     get<&HumanModel::turn_tolerance_rad>, set<&HumanModel::turn_tolerance_rad>},
    {"mistake_rate", "", 0, 1, "an assumption", get<&HumanModel::mistake_rate>,
     set<&HumanModel::mistake_rate>},
    {"lookahead_m", "m", 0.1, 10,
     "the original's simulated input: pure pursuit of the optimal path 1.5 m ahead",
     get<&HumanModel::lookahead_m>, set<&HumanModel::lookahead_m>},
    {"lookahead_spread", "", 0, 3, "an assumption: members alike in how far ahead they aim",
     get<&HumanModel::lookahead_spread>, set<&HumanModel::lookahead_spread>},
    {"aim_offset_m", "m", 0, 3,
     "an assumption: members take the same line (the optimal path); a ring's radius is 0.75 m, so "
     "a member offset by more aims past it",
     get<&HumanModel::aim_offset_m>, set<&HumanModel::aim_offset_m>},
    {"pace_spread", "", 0, 3, "an assumption: members alike in pace", get<&HumanModel::pace_spread>,
     set<&HumanModel::pace_spread>},
    {"reaction_spread", "", 0, 3, "an assumption: members alike in reaction",
     get<&HumanModel::reaction_spread>, set<&HumanModel::reaction_spread>},
    {"tolerance_spread", "", 0, 3,
     "an assumption: 0.3 spans about the original's 0.27..0.8 rad (0.8 / U(1, 3))",
     get<&HumanModel::tolerance_spread>, set<&HumanModel::tolerance_spread>},
    {"turn_release_ratio", "", 0, 1,
     "an assumption, off: a member lets go of a turn where it would have taken it (1)",
     get<&HumanModel::turn_release_ratio>, set<&HumanModel::turn_release_ratio>},
    {"release_spread", "", 0, 3, "an assumption: members alike in holding turns",
     get<&HumanModel::release_spread>, set<&HumanModel::release_spread>},
    {"wall_side_habit", "", 0, 1,
     "an assumption, off: a member heads for the opening as soon as it sees a wall",
     get<&HumanModel::wall_side_habit>, set<&HumanModel::wall_side_habit>},
    {"left_share", "", 0, 1, "an assumption: as many members keep left as right",
     get<&HumanModel::left_share>, set<&HumanModel::left_share>},
    {"wall_search_mean_s", "s", 0.05, 60,
     "an assumption (wall_side_habit only): a few seconds to look along the wall",
     get<&HumanModel::wall_search_mean_s>, set<&HumanModel::wall_search_mean_s>},
    {"sees_drone", "0/1", 0, 1, "an assumption, off: the member does not react to the drone",
     [](const HumanModel& m) { return m.sees_drone ? 1.0 : 0.0; },
     [](HumanModel& m, double v) { m.sees_drone = v >= 0.5; }},
    {"content_skip", "", 0, 1, "an assumption (sees_drone only)", get<&HumanModel::content_skip>,
     set<&HumanModel::content_skip>},
    {"discontent_repeat", "", 0, 1, "an assumption (sees_drone only)",
     get<&HumanModel::discontent_repeat>, set<&HumanModel::discontent_repeat>},
    {"repeat_after_s", "s", 0.05, 3, "an assumption (sees_drone only)",
     get<&HumanModel::repeat_after_s>, set<&HumanModel::repeat_after_s>},
}};

std::span<const HumanParameter> numeric() { return parameters; }

std::string names_list() {
  std::string out = "interval_law";
  for (const HumanParameter& p : numeric()) out += ", " + std::string(p.name);
  return out;
}

std::string range_error(const HumanParameter& p) {
  std::ostringstream out;
  out << p.name << ": expected a number in [" << p.lo << ", " << p.hi << "]";
  return out.str();
}

}  // namespace

std::string_view to_string(IntervalLaw law) {
  switch (law) {
    case IntervalLaw::exponential: return "exponential";
    case IntervalLaw::gamma: return "gamma";
    case IntervalLaw::lognormal: return "lognormal";
  }
  throw std::invalid_argument("unknown law " + std::to_string(static_cast<int>(law)));
}

std::optional<IntervalLaw> parse_interval_law(std::string_view text) {
  for (IntervalLaw l : {IntervalLaw::exponential, IntervalLaw::gamma, IntervalLaw::lognormal})
    if (text == to_string(l)) return l;
  return std::nullopt;
}

std::span<const HumanParameter> human_parameters() { return numeric(); }

const HumanParameter* find_human_parameter(std::string_view name) {
  for (const HumanParameter& p : numeric())
    if (p.name == name) return &p;
  return nullptr;
}

std::string_view interval_law_source() {
  return "an assumption: exponential gaps, as the paper's Poisson-like input (calibrate compares "
         "the three laws by AIC)";
}

std::string validate(const HumanModel& m) {
  for (const HumanParameter& p : numeric()) {
    const double v = p.get(m);
    if (!std::isfinite(v) || v < p.lo || v > p.hi) return range_error(p);
  }
  if (m.interval_min_s >= m.interval_mean_s)
    return "interval_min_s: expected less than interval_mean_s";
  return {};
}

void set_human_parameter(HumanModel& m, std::string_view name, double value) {
  const HumanParameter* p = find_human_parameter(name);
  if (p == nullptr)
    throw std::invalid_argument("unknown human model parameter '" + std::string(name) +
                                "' (valid: " + names_list() + ")");
  if (!std::isfinite(value) || value < p->lo || value > p->hi)
    throw std::invalid_argument(range_error(*p));
  p->set(m, value);
}

HumanModel human_model_from_json(const json& j, const std::string& where) {
  auto fail = [&](const std::string& what) -> HumanModel {
    throw std::runtime_error(where + ": " + what);
  };
  if (!j.is_object()) return fail("expected a JSON object");
  if (auto it = j.find("model"); it != j.end() && *it != "human")
    return fail("model: expected \"human\"");
  const auto params = j.find("parameters");
  if (params == j.end() || !params->is_object())
    return fail("parameters: expected an object of NAME: {\"value\": V, \"source\": S}");
  HumanModel m;
  for (const auto& [name, entry] : params->items()) {
    const json& v = entry.is_object() && entry.contains("value") ? entry["value"] : entry;
    if (name == "interval_law") {
      const auto law = v.is_string() ? parse_interval_law(v.get<std::string>()) : std::nullopt;
      if (!law) return fail("parameters.interval_law: expected exponential, gamma or lognormal");
      m.interval_law = *law;
      continue;
    }
    const HumanParameter* p = find_human_parameter(name);
    if (p == nullptr)
      return fail("parameters." + name + ": unknown parameter (valid: " + names_list() + ")");
    if (!(v.is_number() || (name == "sees_drone" && v.is_boolean())))
      return fail("parameters." + name + ": expected a number");
    const double d = v.is_boolean() ? (v.get<bool>() ? 1.0 : 0.0) : v.get<double>();
    if (!std::isfinite(d) || d < p->lo || d > p->hi) return fail("parameters." + range_error(*p));
    p->set(m, d);
  }
  if (std::string why = validate(m); !why.empty()) return fail("parameters." + why);
  return m;
}

HumanModel read_human_model(const std::filesystem::path& file) {
  std::ifstream in(file);
  if (!in) throw std::runtime_error(file.string() + ": cannot open the crowd model file");
  json j = json::parse(in, nullptr, false);
  if (j.is_discarded()) throw std::runtime_error(file.string() + ": not valid JSON");
  return human_model_from_json(j, file.string());
}

json to_json(const HumanModel& m) {
  json params = json::object();
  params["interval_law"] = {{"value", to_string(m.interval_law)},
                            {"source", interval_law_source()}};
  for (const HumanParameter& p : numeric()) {
    json value = p.get(m);
    if (p.name == "sees_drone") value = m.sees_drone;
    params[std::string(p.name)] = {{"value", value}, {"unit", p.unit}, {"source", p.source}};
  }
  return {{"model", "human"}, {"parameters", params}};
}

json values_json(const HumanModel& m) {
  json out = json::object();
  out["interval_law"] = to_string(m.interval_law);
  for (const HumanParameter& p : numeric()) out[std::string(p.name)] = p.get(m);
  return out;
}

}  // namespace crowddrone::sim
