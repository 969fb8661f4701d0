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
//  - human: the optimal member's judgement with a human's timing and errors
//    (a pause longer than leave_after_s is a departure, which Crowd::poll
//    reports to the arena; the next vote is the return),
//    so that a crowd reproduces the rates the paper observed (see
//    HumanModel below and the README for where each number comes from).
//  - flooder: a malicious member voting at the rate limit (10 votes/s),
//    the single fast voter the paper says Mob falls to.
//  - sybil: one of many identities of one attacker, voting backward at
//    9 votes/s (just under the limit): the Sybil attack measured over
//    loopback against the live server, flown in the evaluation.
#pragma once

#include <cstdint>
#include <deque>
#include <optional>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "aggregators/action.hpp"
#include "aggregators/aggregator.hpp"
#include "sim/arena.hpp"

namespace crowddrone::sim {

enum class BotKind { optimal, random, malicious, idle, human, flooder, sybil };

/// The human-like member's parameters (README, "Simulated crowd members").
struct HumanModel {
  double reaction_median_s = 0.7;  ///< lognormal delay from seeing to voting
  double reaction_sigma = 0.4;     ///< of log(delay)
  double interval_mean_s = 0.87;   ///< exponential gaps between decisions while active (min 0.15 s)
  double active_mean_s = 12.0;     ///< exponential spells of voting...
  double pause_mean_s = 8.7;       ///< ...and of not voting: active 58% of the time
  double leave_after_s = 15.0;     ///< a pause longer than this is a departure (and a return)
  double late_join_fraction = 0.25;
  double late_join_max_s = 60.0;  ///< late joiners arrive at U(0, this)
  double mistake_rate = 0.08;     ///< votes that are a random action
};

/// "optimal:5,malicious:1" -> five optimal members then one malicious.
/// Throws std::invalid_argument saying what is wrong and what is valid.
std::vector<BotKind> parse_crowd(const std::string& spec);
std::string_view to_string(BotKind k);

/// What a bot sees at the moment it decides.
struct Observation {
  const Scenario& scenario;
  const Progress& progress;
  const DroneState& drone;
};

/// The point 1.5 m ahead on the optimal path from the drone (pure pursuit), by
/// the scenario's rules.
Vec2 pursuit_target(const Observation& o, double lookahead_m = 1.5);

class Bot {
 public:
  Bot(BotKind kind, std::uint64_t seed);
  /// The vote due at time t, if one is due; advances the bot's own clock.
  std::optional<agg::Action> poll(double t_s, const Observation& o);
  BotKind kind() const { return kind_; }
  /// Whether the member is connected now (humans leave during long pauses).
  bool present() const { return present_; }

 private:
  agg::Action decide(const Observation& o);
  agg::Action pursue(const Observation& o, bool away);
  std::optional<agg::Action> poll_human(double t_s, const Observation& o);
  double exponential(double mean) { return std::exponential_distribution<>(1.0 / mean)(rng_); }

  BotKind kind_;
  std::mt19937_64 rng_;
  double multiplier_;  // U(1, 3): how readily this member turns
  double next_vote_s_;
  // Human timing.
  HumanModel human_;
  bool present_ = true;
  bool active_ = true;
  double phase_end_s_ = 0;  // when the current active spell or pause ends
  std::deque<std::pair<double, agg::Action>> pending_;  // decided, voted after the reaction delay
};

/// A crowd of bots; member ids are `first_id` + their position in the spec.
class Crowd {
 public:
  Crowd(const std::vector<BotKind>& kinds, std::uint64_t seed, agg::MemberId first_id = 0);

  /// Submits to the arena every vote due at the arena's current time, and
  /// tells it of every member who has left since the last poll (Arena::member_left).
  void poll(Arena& arena);
  std::size_t size() const { return bots_.size(); }

 private:
  std::vector<Bot> bots_;
  std::vector<bool> was_present_;  // by bot, at the last poll
  agg::MemberId first_id_;
};

}  // namespace crowddrone::sim
