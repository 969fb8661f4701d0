// One run: scenario + drone + aggregator + clock, stepped at a fixed dt.
//
// Each step at t = k * dt: the aggregator advances to t (elections), the
// pending votes are counted stamped with t, the newest decision is executed
// under the hold rule (until a newer one arrives or `hold` passes, then the
// drone stops), the physics steps, and the scenario's events are detected at
// t + dt. The same code runs headless (as fast as it can) and live (the
// server sleeps to the wall clock between steps); only the caller differs.
// Not thread-safe: one thread owns an arena.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "aggregators/aggregator.hpp"
#include "sim/physics.hpp"
#include "sim/run_log.hpp"
#include "sim/scenario.hpp"
#include "sim/scenario_rules.hpp"

namespace crowddrone::sim {

struct ArenaConfig {
  double dt_s = 0.001;         ///< physics step, seconds, in [0.0001, 0.01]
  double hold_s = 1.0;         ///< how long a decision is executed without a newer one, [0.01, 600]
  double max_speed_mps = 1.0;  ///< forward speed of linear = +1, [0.01, 5]
  double max_yaw_rate_rps = 1.0;  ///< yaw rate of angular = +1, [0.01, 5]
  double sample_hz = 50.0;        ///< trajectory samples per second, [20, 1000]
  double weights_every_s = 2.0;   ///< how often the aggregator's weights are reported, [0.01, 3600]
  std::uint64_t seed = 1;         ///< ODE's random seed and the DBP sections' coin
  DroneParams drone;
};

/// The one check of these ranges: empty when valid, else
/// "field: expected a number in [lo, hi]" (the field as the JSON key).
std::string validate(const ArenaConfig& config);

/// The walls a run with `seed` made along `trail` (positions in time order,
/// at flight altitude), by the scenario's rules: for redrawing a stored trajectory.
std::vector<Box> walls_along(const Scenario& scenario, const std::vector<Vec2>& trail,
                             std::uint64_t seed);

class Arena final : private agg::DecisionSink, private StepEffects {
 public:
  /// `observer` may be null; it must outlive the arena.
  Arena(const Scenario& scenario, std::unique_ptr<agg::Aggregator> aggregator,
        const ArenaConfig& config, ArenaObserver* observer = nullptr);

  /// Queues a vote; it is counted, stamped with the run time, at the next step.
  void submit_vote(agg::MemberId member, agg::Action action);
  /// The member disconnected (counted at the next step).
  void member_left(agg::MemberId member);

  void step();

  /// Held: votes are still counted and decisions made and logged, but none
  /// is executed (the drone hovers where it is) until released.
  void set_held(bool held) { held_ = held; }
  bool held() const { return held_; }

  double time_s() const { return static_cast<double>(steps_) * config_.dt_s; }
  /// Whether the scenario's rules have ended the run (DBP: the goal).
  bool finished() const { return rules_->finished(scenario_, progress_); }
  const DroneState& drone() const { return physics_.state(); }
  const Progress& progress() const { return progress_; }
  const Scenario& scenario() const { return scenario_; }
  const ArenaConfig& config() const { return config_; }
  const agg::Aggregator& aggregator() const { return *aggregator_; }
  /// The decision the last step executed, if any was in force.
  std::optional<agg::Decision> executing() const { return executing_; }
  /// Distance from the drone to what it should reach next (the rules' target).
  double distance_to_target_m() const;

 private:
  void decide(double t_s, agg::Decision d) override;
  void emit(EventKind kind, int index, std::string data) override;
  void add_wall(const Box& wall) override;
  int toss() override;
  void detect_events(Vec3 before, Vec3 after, double t_s);
  void record_sample(double t_s);

  struct Pending {
    agg::MemberId member;
    agg::Action action;
    bool leave;
  };

  const Scenario& scenario_;
  const ScenarioRules* rules_;
  std::unique_ptr<agg::Aggregator> aggregator_;
  ArenaConfig config_;
  ArenaObserver* observer_;
  Physics physics_;
  Progress progress_;
  std::mt19937_64 coin_;  // the sections' coin: seeded by section_coin(seed)
  std::vector<Pending> pending_;
  std::optional<DecisionRecord> current_;   // the newest decision
  std::optional<agg::Decision> executing_;  // what the last step executed
  std::int64_t steps_ = 0;
  std::int64_t sample_every_ = 20;     // steps between samples
  std::int64_t weights_every_ = 2000;  // steps between weight reports
  double last_touch_s_ = -1e9;
  double event_t_s_ = 0;  // the time of the events the rules emit during a step
  bool held_ = false;
};

}  // namespace crowddrone::sim
