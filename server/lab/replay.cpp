#include "server/lab/replay.hpp"

#include <cmath>

#include "server/store/run_params.hpp"

namespace crowddrone::server {

sim::SimulationSpec spec_of(const StoredRun& run) {
  const RunParams p = decode(run.params_json);  // defaults for anything the run lacks
  sim::SimulationSpec s;
  s.aggregator = run.aggregator;
  s.params = p.params;
  s.arena = p.arena;
  s.arena.seed = static_cast<std::uint64_t>(run.seed);
  s.duration_s = run.duration_s;
  return s;
}

sim::SimulationResult replay(const StoredRun& run, const sim::Scenario& scenario,
                             const std::string& aggregator,
                             const std::function<void(const sim::Arena&)>& each_step) {
  sim::SimulationSpec spec = spec_of(run);
  spec.aggregator = aggregator;
  sim::SimulationResult result;
  sim::Arena arena(scenario, agg::make_aggregator(aggregator, spec.params), spec.arena,
                   &result.log);
  const auto& votes = run.log.votes;
  std::vector<const sim::Event*> leaves;
  for (const sim::Event& e : run.log.events)
    if (e.kind == sim::EventKind::member_left) leaves.push_back(&e);
  std::size_t v = 0, l = 0;
  const double dt = spec.arena.dt_s;
  const auto steps = static_cast<std::int64_t>(std::llround(run.duration_s / dt));
  for (std::int64_t k = 0; k < steps && !arena.finished(); ++k) {
    const double t = arena.time_s();
    // Inputs recorded at this step (stamped t = k * dt) go in, in their order.
    while (l < leaves.size() && leaves[l]->t_s <= t + dt / 2)
      arena.member_left(static_cast<agg::MemberId>(leaves[l++]->index));
    while (v < votes.size() && votes[v].t_s <= t + dt / 2) {
      arena.submit_vote(votes[v].member, votes[v].action);
      ++v;
    }
    if (each_step) each_step(arena);
    arena.step();
  }
  result.simulated_s = arena.time_s();
  result.finished = arena.finished();
  result.metrics =
      sim::compute_metrics(scenario, spec.arena.hold_s, result.simulated_s, result.log);
  return result;
}

}  // namespace crowddrone::server
