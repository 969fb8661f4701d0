// Encoding and decoding runs.params (run_params.hpp) with nlohmann-json.
#include "server/store/run_params.hpp"

#include <array>
#include <cmath>

namespace crowddrone::server {

namespace {

/// A named number and where it lives in RunParams (the one list both
/// directions use, so that a key cannot be written and not read).
struct NumberKey {
  const char* key;
  double agg::Params::*param;       // set for the aggregator's parameters,
  double sim::ArenaConfig::*arena;  // else this one
};

constexpr std::array<NumberKey, 8> number_keys = {{
    {"window_s", &agg::Params::window_s, nullptr},
    {"alpha", &agg::Params::alpha, nullptr},
    {"w0", &agg::Params::w0, nullptr},
    {"hold_s", nullptr, &sim::ArenaConfig::hold_s},
    {"max_speed_mps", nullptr, &sim::ArenaConfig::max_speed_mps},
    {"max_yaw_rate_rps", nullptr, &sim::ArenaConfig::max_yaw_rate_rps},
    {"dt_s", nullptr, &sim::ArenaConfig::dt_s},
    {"sample_hz", nullptr, &sim::ArenaConfig::sample_hz},
}};
constexpr const char* crowd_key = "crowd";

double& field(RunParams& p, const NumberKey& k) {
  return k.param != nullptr ? p.params.*(k.param) : p.arena.*(k.arena);
}
double field(const RunParams& p, const NumberKey& k) {
  return k.param != nullptr ? p.params.*(k.param) : p.arena.*(k.arena);
}

bool named(const std::string& key) {
  if (key == crowd_key) return true;
  for (const NumberKey& k : number_keys)
    if (key == k.key) return true;
  return false;
}

}  // namespace

std::string encode(const RunParams& p) {
  nlohmann::ordered_json j = nlohmann::ordered_json::object();
  for (const NumberKey& k : number_keys) {
    const double v = field(p, k);
    if (std::isfinite(v))
      j[k.key] = v;
    else
      j[k.key] = nullptr;
  }
  j[crowd_key] = p.crowd;
  if (p.extra.is_object())
    for (const auto& [key, value] : p.extra.items())
      if (!named(key)) j[key] = value;
  // Invalid UTF-8 in a string is replaced rather than thrown on.
  return j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
}

RunParams decode(std::string_view json) {
  RunParams p;
  const nlohmann::json j = nlohmann::json::parse(json.begin(), json.end(), nullptr, false);
  if (!j.is_object()) return p;
  for (const NumberKey& k : number_keys) {
    const auto it = j.find(k.key);
    if (it != j.end() && it->is_number()) field(p, k) = it->get<double>();
  }
  if (const auto it = j.find(crowd_key); it != j.end() && it->is_string())
    p.crowd = it->get<std::string>();
  for (const auto& [key, value] : j.items())
    if (!named(key)) p.extra[key] = value;
  return p;
}

}  // namespace crowddrone::server
