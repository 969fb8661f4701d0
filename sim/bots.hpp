// Simulated crowd members, as in the original CrowdDrone's simulated input.
//
// Each member decides from what it observes (the drone's pose, the scenario
// and its progress) with its own seeded random source, and waits U(0.2, 2.0)
// seconds between votes:
//  - optimal: pure pursuit of the optimal path (look-ahead 1.5 m); votes a turn
//    when the heading error times a personal multiplier drawn from U(1, 3)
//    exceeds 0.8 rad, otherwise forward. What it pursues is the scenario
//    kind's rule (ScenarioRules::pursuit_target): in the blocked path, the
//    gap of every wall that has appeared ahead, then the goal.
//  - malicious: the same pursuit of the point opposite the optimal one, so it
//    steers away from the path.
//  - random: one of the four actions, uniformly.
//  - idle: never votes.
//  - human: the pursuit with a person's timing, view delay, aim, tolerance,
//    habits and errors, by a HumanModel (crowd_model.hpp; its table says where each
//    number comes from): a pause longer than leave_after_s is a departure, which
//    Crowd::poll reports to the arena, and the next vote is the return.
//  - flooder: a malicious member voting at the rate limit (10 votes/s),
//    the single fast voter the paper says Mob falls to.
//  - sybil: one of many identities of one attacker, voting backward at
//    9 votes/s (just under the limit): the Sybil attack measured over
//    loopback against the live server, flown in the evaluation.
#pragma once

#include <cstdint>
#include <deque>
#include <memory>
#include <optional>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "aggregators/action.hpp"
#include "aggregators/aggregator.hpp"
#include "sim/arena.hpp"
#include "sim/crowd_model.hpp"

namespace crowddrone::sim {

enum class BotKind { optimal, random, malicious, idle, human, flooder, sybil };

/// A crowd as written: its members' kinds, and the model its human members
/// follow (one per crowd).
struct CrowdSpec {
  std::vector<BotKind> kinds;
  HumanModel human;
  std::string human_file;  ///< where the model came from ("" = the built-in defaults)
};

/// "optimal:5,malicious:1" -> five optimal members then one malicious;
/// "human@model.json:8" -> eight human members following that model file.
/// Throws std::invalid_argument saying what is wrong and what is valid (and
/// std::runtime_error for a model file that cannot be read).
CrowdSpec parse_crowd_spec(const std::string& spec);
/// The kinds of parse_crowd_spec(spec).
std::vector<BotKind> parse_crowd(const std::string& spec);
std::string_view to_string(BotKind k);

/// What a bot sees at the moment it decides.
struct Observation {
  const Scenario& scenario;
  const Progress& progress;
  const DroneState& drone;
  std::optional<agg::Decision> executing = std::nullopt;  ///< what the drone does now
};

/// The longest a member's view may lag (a member's view_delay_s, with its
/// spread, is cut to this).
constexpr double max_view_delay_s = 5.0;

/// What the crowd has seen lately: the drone, the scenario's progress and what
/// the drone executes, every 10 ms, for max_view_delay_s; a member whose view
/// lags sees the snapshot of that long ago (HumanModel::view_delay_s). The
/// progress, which changes a few times a run, is copied only when it has.
class ViewHistory {
 public:
  struct Snapshot {
    double t_s;
    DroneState drone;
    std::shared_ptr<const Progress> progress;
    std::optional<agg::Decision> executing;
  };
  void record(double t_s, const Observation& o);
  /// The latest snapshot at or before t_s (the first one for a time before
  /// it); null before any.
  const Snapshot* at(double t_s) const;

 private:
  std::deque<Snapshot> snapshots_;
};

/// The point 1.5 m ahead on the optimal path from the drone (pure pursuit), by
/// the scenario's rules.
Vec2 pursuit_target(const Observation& o, double lookahead_m = 1.5);

/// A human member's judgement (a vote that is not a random action), from its
/// heading errors (rad, positive to the left): to the pursuit target, and,
/// while it keeps to its side of a wall, to that side's target. The side is
/// followed unless it is within a right angle of the opening's way; a turn
/// when the error is over the tolerance, or, while the member holds a turn to
/// that side (`last`: the last vote it pressed before it looked), over
/// `release_ratio` times the tolerance.
/// `crowddrone calibrate` reads the log with it too.
agg::Action human_judgement(double opening_error_rad, std::optional<double> side_error_rad,
                            std::optional<agg::Action> last, double tolerance_rad,
                            double release_ratio);

class Bot {
 public:
  /// `human` is used by a human member only.
  Bot(BotKind kind, std::uint64_t seed, const HumanModel& human = {});
  /// The vote due at time t, if one is due; advances the bot's own clock.
  /// `o` is what is there now; a human member whose view lags decides on
  /// `history` (without it, on `o`).
  std::optional<agg::Action> poll(double t_s, const Observation& o,
                                  const ViewHistory* history = nullptr);
  /// How old what this member sees is (0 but for a human member).
  double view_delay_s() const { return view_delay_s_; }
  BotKind kind() const { return kind_; }
  /// Whether the member is connected now (humans leave during long pauses).
  bool present() const { return present_; }

 private:
  agg::Action decide(const Observation& o);
  agg::Action pursue(const Observation& o, bool away);
  std::optional<agg::Action> poll_human(double t_s, const Observation& o,
                                        const ViewHistory* history);
  void plan_human(double until_s);
  void decide_human(double t_s, const Observation& now, const ViewHistory* history);
  Vec2 aim_point(const Observation& seen) const;
  struct Planned;
  void plan_vote(const Planned& p);
  double gap();
  double exponential(double mean) { return std::exponential_distribution<>(1.0 / mean)(rng_); }
  double uniform() { return std::uniform_real_distribution<>(0, 1)(rng_); }
  double lognormal_factor(double sigma) {
    return sigma > 0 ? std::exp(sigma * std::normal_distribution<>(0, 1)(rng_)) : 1.0;
  }

  BotKind kind_;
  std::mt19937_64 rng_;
  double multiplier_;  // U(1, 3): how readily this member turns
  double next_vote_s_;
  bool present_ = true;
  // A human member: its model, its own draws, and its plan of votes.
  HumanModel human_;
  double pace_ = 1, reaction_scale_ = 1, tolerance_rad_ = 0.4;
  double view_delay_s_ = 0;
  double lookahead_m_ = 1.5, aim_offset_m_ = 0;  // where it aims: how far ahead, how far beside
  // Its habits: the ratio at which it lets go of a turn, the last vote it
  // pressed (what it holds when it looks), its side and, while it keeps to
  // that side of a new wall, until when.
  double release_ratio_ = 1;
  std::optional<agg::Action> last_cast_;
  bool left_ = true;
  std::size_t walls_seen_ = 0;
  double side_until_s_ = -1;
  struct Planned {
    double decide_s;  // when the member looks (vote_s minus the reaction)
    double vote_s;    // when the key is pressed
    std::optional<agg::Action> action;
    bool skip = false;  // seen the drone doing it already: no press
  };
  std::deque<Planned> plan_;                      // by vote_s
  std::deque<std::pair<double, double>> absent_;  // [from, to): not joined yet, or gone
  bool planning_active_ = false;                  // the timeline generated so far ends...
  double planned_phase_end_s_ = 0;                // ...in a spell or pause ending here,
  double planned_next_vote_s_ = 0;                // with this vote next
};

/// A crowd of bots; member ids are `first_id` + their position in the spec.
class Crowd {
 public:
  Crowd(const std::vector<BotKind>& kinds, std::uint64_t seed, agg::MemberId first_id = 0,
        const HumanModel& human = {});

  /// Submits to the arena every vote due at the arena's current time, and
  /// tells it of every member who has left since the last poll (Arena::member_left).
  void poll(Arena& arena);
  std::size_t size() const { return bots_.size(); }

 private:
  std::vector<Bot> bots_;
  std::vector<bool> was_present_;  // by bot, at the last poll
  agg::MemberId first_id_;
  bool keeps_history_ = false;  // some member's view lags
  ViewHistory history_;
};

}  // namespace crowddrone::sim
