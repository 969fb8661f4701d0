// `crowddrone replay`: a stored crowd's votes, at their recorded times,
// through another aggregator, with the metrics side by side.
#include <cstdio>
#include <iostream>
#include <nlohmann/json.hpp>

#include "server/cli/cli.hpp"
#include "server/lab/replay.hpp"
#include "server/store/log_reader.hpp"

namespace crowddrone::server {

namespace {
constexpr OptionSpec replay_options[] = {
    {"db", "FILE", "a CrowdDrone log (required)"},
    {"run", "N", "the run whose votes to replay (required)"},
    {"aggregator", "A", "the aggregator to replay them through (default: the run's own)"},
    {"config-dir", "DIR", "where scenarios/*.json are"},
    {"help", "", "this text"},
};
}  // namespace

int replay_command(std::span<const std::string> args) {
  const Options opts(args, replay_options);
  if (opts.has("help")) {
    std::cout << "Usage: crowddrone replay --db FILE --run N [--aggregator A]\n"
                 "Flies run N's recorded votes, at their recorded times, through another "
                 "aggregator and prints\nthe metrics side by side with the original.\n\n"
              << describe(replay_options);
    return 0;
  }
  const std::string db = opts.required("db");
  const auto id = static_cast<std::int64_t>(opts.number("run", -1));
  if (!opts.has("run") || id < 0) throw UsageError("option '--run' is required (N >= 1)");
  if (auto a = opts.get("aggregator")) {
    try {
      agg::make_aggregator(*a);
    } catch (const std::invalid_argument& e) {
      throw UsageError(e.what());
    }
  }
  try {
    const StoredRun run = load_run(db, id);
    const sim::Scenario sc = sim::find_scenario(run.scenario, config_dir(opts));
    const std::string aggregator = opts.get("aggregator").value_or(run.aggregator);
    const sim::Metrics original =
        sim::compute_metrics(sc, spec_of(run).arena.hold_s, run.duration_s, run.log);
    const sim::SimulationResult r = replay(run, sc, aggregator);
    const nlohmann::ordered_json out = {
        {"run", id},
        {"scenario", run.scenario},
        {"votes", run.log.votes.size()},
        {"original",
         {{"aggregator", run.aggregator},
          {"metrics", nlohmann::ordered_json::parse(sim::to_json(original, -1))}}},
        {"replay",
         {{"aggregator", aggregator},
          {"metrics", nlohmann::ordered_json::parse(sim::to_json(r.metrics, -1))}}}};
    std::cout << out.dump(2) << "\n";
    std::fprintf(stderr, "replay: run %lld (%s, %zu votes) through %s: %d rings vs %d, %s\n",
                 static_cast<long long>(id), run.aggregator.c_str(), run.log.votes.size(),
                 aggregator.c_str(), r.metrics.rings_passed, original.rings_passed,
                 r.metrics.goal_reached ? "goal reached" : "goal not reached");
  } catch (const std::exception& e) {
    std::cerr << "crowddrone replay: " << e.what() << "\n";
    return 1;
  }
  return 0;
}

}  // namespace crowddrone::server
