// The paper's evaluation metrics (section 5.2) plus rings per minute,
// collisions and time to goal, as a pure function of a run's records: the
// same numbers come from a headless run's RunLog and from a stored log.
#pragma once

#include <optional>
#include <string>
#include <string_view>

#include "sim/run_log.hpp"
#include "sim/scenario.hpp"

namespace crowddrone::sim {

struct Metrics {
  double duration_s = 0;
  int votes = 0;
  int voters = 0;  ///< distinct members who voted
  int decisions = 0;
  std::optional<double> time_between_rings_s;  ///< mean interval between consecutive rings
  std::optional<double> positional_error_m;  ///< time-weighted mean distance from the optimal path
  double stationary_s_per_min = 0;           ///< executed linear component 0 (or nothing)
  double inaction_s_per_min = 0;             ///< executed (0, 0) or nothing
  double input_rate_per_min = 0;             ///< votes per minute, whole crowd
  std::optional<double> input_rate_per_member_per_min;
  double unique_voters_per_window = 0;    ///< distinct voters per 2 s window (paper: 4.4)
  std::optional<double> reaction_time_s;  ///< DBP: mean over walls the drone reacted to
  int walls_spawned = 0;
  int walls_reacted = 0;
  int rings_passed = 0;
  double rings_per_min = 0;
  int collisions = 0;
  bool goal_reached = false;
  std::optional<double> time_to_goal_s;
};

/// The metrics that apply to some scenario kinds only (ScenarioRules::metric_applies);
/// every other metric applies to every kind.
inline constexpr std::string_view kind_metric_keys[] = {"time_between_rings_s",
                                                        "positional_error_m", "reaction_time_s"};

/// Computes every metric from the records of a run of `duration_s` seconds
/// executed with `hold_s`. Metrics that do not apply to the scenario's kind
/// (or lack data) are empty.
Metrics compute_metrics(const Scenario& scenario, double hold_s, double duration_s,
                        const RunLog& log);

/// The heading change that counts as a reaction to a wall (paper section 5.2).
inline constexpr double reaction_heading_rad = 20.0 * std::numbers::pi / 180.0;

/// The metrics as one JSON object (nulls for empty values).
std::string to_json(const Metrics& m, int indent = 2);

}  // namespace crowddrone::sim
