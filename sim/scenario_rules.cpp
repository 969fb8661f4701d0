#include "sim/scenario_rules.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace crowddrone::sim {

double event_number(double v) { return std::round(v * 1000) / 1000; }

const ScenarioRules& rules_for(std::string_view kind) {
  for (const ScenarioRules* k : scenario_kinds())
    if (k->kind() == kind) return *k;
  std::string valid;
  for (const ScenarioRules* k : scenario_kinds())
    valid += (valid.empty() ? "" : ", ") + std::string(k->kind());
  throw ScenarioError("unknown scenario kind '" + std::string(kind) + "' (valid: " + valid + ")");
}

std::optional<int> next_ring_id(const Scenario& s, const Progress& p) {
  return s.rules().next_ring_id(s, p);
}

ProgressSummary summarize(const Scenario& s, const Progress& p) {
  const ScenarioRules& rules = s.rules();
  ProgressSummary out;
  out.rings_passed = p.rings_passed;
  out.next_ring_id = rules.next_ring_id(s, p);
  out.walls_spawned = static_cast<int>(std::count(p.fired.begin(), p.fired.end(), true));
  out.collisions = p.collisions;
  out.finished = rules.finished(s, p);
  return out;
}

}  // namespace crowddrone::sim
