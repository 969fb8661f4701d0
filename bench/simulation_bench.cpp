// Real-time factor of a headless run: the figure of eight with 8 optimal
// members at 1 kHz physics, rendering off, on one core. Target: >= 100x.
// Run by hand: build/release/bench/simulation_bench
#include <benchmark/benchmark.h>

#include "sim/simulation.hpp"

using namespace crowddrone::sim;

namespace {

void BM_simulate(benchmark::State& state, const char* scenario, const char* aggregator) {
  const Scenario s = find_scenario(scenario, CROWDDRONE_CONFIG_DIR);
  SimulationSpec spec;
  spec.aggregator = aggregator;
  spec.crowd = parse_crowd("optimal:8");
  spec.duration_s = 60;
  double simulated = 0;
  std::uint64_t seed = 1;
  for (auto _ : state) {
    spec.arena.seed = seed++;
    const SimulationResult r = simulate(s, spec);
    simulated += r.simulated_s;
    benchmark::DoNotOptimize(r.metrics.rings_passed);
  }
  // Simulated seconds per second of CPU time: the real-time factor.
  state.counters["real_time_factor"] = benchmark::Counter(simulated, benchmark::Counter::kIsRate);
  state.counters["steps_per_s"] =
      benchmark::Counter(simulated / spec.arena.dt_s, benchmark::Counter::kIsRate);
}

}  // namespace

BENCHMARK_CAPTURE(BM_simulate, foe_borda, "figure-of-eight", "borda")
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_simulate, foe_majority, "figure-of-eight", "majority")
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_simulate, foe_leader, "figure-of-eight", "leader")
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_simulate, dbp_borda, "dynamic-blocked-path", "borda")
    ->Unit(benchmark::kMillisecond);

BENCHMARK_MAIN();
