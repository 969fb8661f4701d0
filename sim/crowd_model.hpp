// The human-like crowd member's model (bots.hpp, kind `human`): every
// parameter as one typed field, with its range, unit and the source of its
// default, in one table that the model file, the evaluation's sweep and the
// table in docs/SIMULATION.md all use.
//
// A member's timing is an alternating renewal process: spells of voting and
// pauses, each exponential; within a spell its votes follow a renewal
// process whose gaps are `interval_min_s` plus a draw of `interval_law`,
// `interval_mean_s` on average (a shifted law: the shift is the shortest gap
// a log shows, and the rest is fitted as the law itself). Each vote is
// decided on what the member saw `reaction` seconds before casting it
// (lognormal), so the vote times are the renewal process itself and the
// reaction shows as the lag to a wall's appearance. Its judgement: the
// pursuit of the optimal path, a turn vote when the heading error exceeds the
// member's turn tolerance, otherwise forward; `mistake_rate` of votes are a
// random action instead. Members differ: each draws its own pace, reaction,
// view delay, tolerance and look-ahead as the model's value times a
// lognormal factor of median 1 and log-sd `*_spread`, and its aim beside the
// path (`aim_offset_m`); and its habits: how long it holds a turn, and which
// way it first goes around a wall that appears.
//
// A model file (config/crowd/default.json; `crowddrone calibrate` writes
// one) is {"model": "human", "parameters": {NAME: {"value": V, "source": S}
// or NAME: V, ...}}: every parameter optional (a missing one keeps its
// default), an unknown one an error.
#pragma once

#include <filesystem>
#include <nlohmann/json_fwd.hpp>
#include <optional>
#include <span>
#include <string>
#include <string_view>

namespace crowddrone::sim {

enum class IntervalLaw { exponential, gamma, lognormal };
/// Throws std::invalid_argument for a value that is not one of the three.
std::string_view to_string(IntervalLaw law);
std::optional<IntervalLaw> parse_interval_law(std::string_view text);

struct HumanModel {
  // Timing.
  IntervalLaw interval_law = IntervalLaw::exponential;
  double interval_mean_s = 0.87;  ///< mean gap between votes within a spell
  double interval_shape = 1.0;    ///< gamma: shape k; lognormal: log-sd; exponential: unused
  double interval_min_s = 0.15;   ///< the shift: no gap is shorter (a key press)
  double reaction_median_s = 0.7;
  double reaction_sigma = 0.4;  ///< of log(reaction)
  /// What the member sees is the drone as it was this long before it looks
  /// (the picture's age: the video's lag), each member its own, a lognormal
  /// factor (log-sd `view_delay_spread`) times this median.
  double view_delay_s = 0.065;
  double view_delay_spread = 0.0;
  double active_mean_s = 12.0;  ///< exponential spells of voting...
  double pause_mean_s = 8.7;    ///< ...and of not voting
  double leave_after_s = 15.0;  ///< a pause longer than this is a departure (and its end a return)
  double late_join_fraction = 0.25;
  double late_join_max_s = 60.0;  ///< late joiners arrive at U(0, this)
  // Judgement.
  double turn_tolerance_rad = 0.4;  ///< heading error beyond which the member votes a turn
  double mistake_rate = 0.08;       ///< share of votes that are a random action
  /// Where the member aims: the point `lookahead_m` ahead on the optimal path
  /// (pure pursuit), each member its own look-ahead, a lognormal factor
  /// (log-sd `lookahead_spread`) times this; and `aim_offset_m` beside it:
  /// each member's offset, a normal draw of mean 0 and this sd (positive: to
  /// its left, at right angles to its line of sight), is the line it takes
  /// through a ring or a gap. Members who differ here disagree on where to go.
  double lookahead_m = 1.5;
  double lookahead_spread = 0.0;
  double aim_offset_m = 0.0;
  // How members differ (log-sd of each member's factor; 0: all alike).
  double pace_spread = 0.0;
  double reaction_spread = 0.0;
  double tolerance_spread = 0.3;
  // Habits, each member its own (off by default: no log of people to fit
  // them to yet; calibrate fits both).
  // Holding a turn: when the last vote it pressed before it looks was a
  // turn, the member votes that turn again while the heading error is still
  // on that side and over `turn_release_ratio` times its tolerance (1: no
  // hold; 0.5: it lets go at half the error that made it turn), the
  // member's ratio a lognormal factor (`release_spread`) times this, at most 1.
  double turn_release_ratio = 1.0;
  double release_spread = 0.0;
  // Going around a wall: each member has a side, the left with probability
  // `left_share`. When a wall appears (kinds with obstacles that appear:
  // ScenarioRules::side_target), with probability `wall_side_habit` the
  // member first heads for its side of the wall instead of the opening, for
  // an exponential time of mean `wall_search_mean_s` from the wall's
  // appearance, and then for the opening (a side within a right angle of the
  // opening's way is the opening's: the member heads for the opening).
  double wall_side_habit = 0.0;
  double left_share = 0.5;
  double wall_search_mean_s = 3.0;
  // A member who sees the drone (an assumption, off by default): when the
  // drone already executes what the member wants, the vote is skipped with
  // probability `content_skip`; when it executes something else, the member
  // presses again `repeat_after_s` later with probability `discontent_repeat`.
  bool sees_drone = false;
  double content_skip = 0.5;
  double discontent_repeat = 0.5;
  double repeat_after_s = 0.3;

  friend bool operator==(const HumanModel&, const HumanModel&) = default;
};

/// One numeric parameter of the model ("interval_law" is the one that is text;
/// booleans read as 0/1).
struct HumanParameter {
  std::string_view name;
  std::string_view unit;
  double lo, hi;
  std::string_view source;  ///< where the default comes from
  double (*get)(const HumanModel&);
  void (*set)(HumanModel&, double);
};

/// Every numeric parameter, in the model file's order.
std::span<const HumanParameter> human_parameters();
/// The parameter called `name`, or nullptr.
const HumanParameter* find_human_parameter(std::string_view name);
/// The source of interval_law's default.
std::string_view interval_law_source();

/// Empty when every value is in its range, else "NAME: expected a number in [lo, hi]".
std::string validate(const HumanModel& m);

/// Sets parameter `name` (a numeric one) to `value`; throws std::invalid_argument
/// naming the valid parameters, or the range.
void set_human_parameter(HumanModel& m, std::string_view name, double value);

/// Reads a model file; throws std::runtime_error "FILE: what" for a missing
/// file, bad JSON, an unknown parameter or a value out of its range.
HumanModel read_human_model(const std::filesystem::path& file);
/// The model from parsed JSON (the same rules); `where` names it in errors.
HumanModel human_model_from_json(const nlohmann::json& j, const std::string& where);
/// {"model": "human", "parameters": {NAME: {"value": V, "source": S}}}, each
/// source the default's (a caller that fitted a value replaces it).
nlohmann::json to_json(const HumanModel& m);
/// The values only, {NAME: V, ...}: what a run's parameters record.
nlohmann::json values_json(const HumanModel& m);

}  // namespace crowddrone::sim
