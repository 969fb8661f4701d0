#include "sim/simulation.hpp"

namespace crowddrone::sim {

namespace {
// Sends every record to the run's log and to an optional second observer.
struct Tee final : ArenaObserver {
  RunLog& log;
  ArenaObserver* also;
  Tee(RunLog& l, ArenaObserver* a) : log(l), also(a) {}
  void on_vote(const VoteRecord& v) override {
    log.on_vote(v);
    if (also) also->on_vote(v);
  }
  void on_decision(const DecisionRecord& d) override {
    log.on_decision(d);
    if (also) also->on_decision(d);
  }
  void on_sample(const Sample& s) override {
    log.on_sample(s);
    if (also) also->on_sample(s);
  }
  void on_event(const Event& e) override {
    log.on_event(e);
    if (also) also->on_event(e);
  }
  void on_weights(double t_s, const agg::Snapshot& s) override {
    if (also) also->on_weights(t_s, s);
  }
};
}  // namespace

SimulationResult simulate(const Scenario& scenario, const SimulationSpec& spec,
                          ArenaObserver* also) {
  SimulationResult result;
  Tee tee(result.log, also);
  Arena arena(scenario, agg::make_aggregator(spec.aggregator, spec.params), spec.arena, &tee);
  Crowd crowd(spec.crowd, spec.arena.seed, 0, spec.human);
  const auto steps = static_cast<std::int64_t>(std::llround(spec.duration_s / spec.arena.dt_s));
  for (std::int64_t k = 0; k < steps && !arena.finished(); ++k) {
    crowd.poll(arena);
    arena.step();
  }
  result.simulated_s = arena.time_s();
  result.finished = arena.finished();
  result.metrics = compute_metrics(scenario, spec.arena.hold_s, result.simulated_s, result.log);
  return result;
}

}  // namespace crowddrone::sim
