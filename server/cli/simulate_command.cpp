// `crowddrone simulate`: one headless run with simulated crowd members.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>

#include <nlohmann/json.hpp>

#include "server/cli/cli.hpp"
#include "server/store/run_params.hpp"
#include "server/store/store.hpp"
#include "sim/simulation.hpp"

namespace crowddrone::server {

namespace {

constexpr OptionSpec simulate_options[] = {
    {"scenario", "S", "figure-of-eight, dynamic-blocked-path, or a scenario file (required)"},
    {"aggregator", "A", "mob, leader, majority, borda, weighted-borda or kemeny (default borda)"},
    {"crowd", "SPEC",
     "simulated members, e.g. optimal:5,malicious:1 or human@model.json:8 (default optimal:5)"},
    {"duration", "T", "run time: 300, 300s, 5m or 1h (default 5m); the DBP goal ends a run early"},
    {"seed", "N", "random seed of the physics, the wall sections and the crowd (default 1)"},
    {"out", "FILE", "also write the metrics JSON to FILE"},
    {"trajectory", "FILE.csv", "write the trajectory samples as CSV"},
    {"db", "FILE", "log the run to a SQLite database (the live server's schema, mode simulated)"},
    {"window", "S", "election window d in seconds (default 2)"},
    {"alpha", "A", "weight decay (default 0.94)"},
    {"w0", "W", "initial weight (default 0.5)"},
    {"hold", "S", "seconds a decision is executed without a newer one (default 1)"},
    {"max-speed", "M/S", "forward speed of a forward decision (default 1)"},
    {"max-yaw-rate", "RAD/S", "yaw rate of a turn decision (default 1)"},
    {"config-dir", "DIR", "where scenarios/*.json are (default: the source tree's config/)"},
    {"help", "", "this text"},
};

void write_trajectory(const std::string& path, const sim::RunLog& log) {
  std::ofstream out(path);
  if (!out) throw std::runtime_error("cannot write " + path);
  out << "t,x,y,z,yaw,vx,vy,vz,yaw_rate,linear,angular,executing\n";
  char line[256];
  for (const sim::Sample& s : log.samples) {
    std::snprintf(line, sizeof line, "%.3f,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f,%d,%d,%d\n",
                  s.t_s, s.position_m.x, s.position_m.y, s.position_m.z, s.yaw_rad,
                  s.velocity_mps.x, s.velocity_mps.y, s.velocity_mps.z, s.yaw_rate_rps,
                  s.executed.linear, s.executed.angular, s.executing ? 1 : 0);
    out << line;
  }
  if (!out.flush()) throw std::runtime_error("error writing " + path);
}

}  // namespace

int simulate_command(std::span<const std::string> args) {
  const Options opts(args, simulate_options);
  if (opts.has("help")) {
    std::cout << "Usage: crowddrone simulate --scenario S [--aggregator A] [--crowd SPEC]\n"
                 "                           [--duration T] [--seed N] [--out FILE] "
                 "[--trajectory FILE.csv]\n"
                 "Runs one headless flight, as fast as the machine allows, and prints its "
                 "metrics as JSON.\n\n"
              << describe(simulate_options);
    return 0;
  }
  sim::SimulationSpec spec;
  spec.aggregator = opts.get("aggregator").value_or("borda");
  spec.params = {opts.number("window", spec.params.window_s),
                 opts.number("alpha", spec.params.alpha), opts.number("w0", spec.params.w0)};
  const std::string crowd_spec = opts.get("crowd").value_or("optimal:5");
  try {
    sim::CrowdSpec crowd = sim::parse_crowd_spec(crowd_spec);
    spec.crowd = std::move(crowd.kinds);
    spec.human = crowd.human;
  } catch (const std::invalid_argument& e) {
    throw UsageError(std::string("--crowd: ") + e.what());
  } catch (const std::runtime_error& e) {  // a model file that cannot be read
    throw UsageError(std::string("--crowd: ") + e.what());
  }
  spec.duration_s = parse_duration(opts.get("duration").value_or("5m"));
  const double seed = opts.number("seed", 1);
  if (seed < 0 || seed != std::floor(seed) || seed > 9e15)
    throw UsageError("option '--seed' expects a whole number >= 0");
  spec.arena.seed = static_cast<std::uint64_t>(seed);
  spec.arena.hold_s = opts.number("hold", spec.arena.hold_s);
  spec.arena.max_speed_mps = opts.number("max-speed", spec.arena.max_speed_mps);
  spec.arena.max_yaw_rate_rps = opts.number("max-yaw-rate", spec.arena.max_yaw_rate_rps);
  // The same ranges as the configuration's run section: the layers' own checks.
  if (std::string why = agg::validate(spec.params); !why.empty()) throw UsageError(why);
  if (std::string why = sim::validate(spec.arena); !why.empty()) throw UsageError(why);
  try {
    agg::make_aggregator(spec.aggregator, spec.params);
  } catch (const std::invalid_argument& e) {
    throw UsageError(e.what());
  }

  const std::string scenario_name = opts.required("scenario");
  sim::Scenario scenario;
  try {
    scenario = sim::find_scenario(scenario_name, config_dir(opts));
  } catch (const sim::ScenarioError& e) {
    std::cerr << "crowddrone simulate: " << e.what() << "\n";
    return 1;
  }

  std::unique_ptr<Store> store;
  std::unique_ptr<StoreObserver> recorder;
  std::int64_t run_id = 0;
  if (auto db = opts.get("db")) {
    try {
      store = std::make_unique<Store>(*db);
      run_id = store->begin_run({scenario.name, spec.aggregator,
                                 encode({spec.params, spec.arena, crowd_spec}),
                                 static_cast<std::int64_t>(spec.arena.seed), "simulated"});
      for (std::size_t i = 0; i < spec.crowd.size(); ++i)
        store->worker(run_id, static_cast<std::int64_t>(i), "bot-" + std::to_string(i),
                      std::string(sim::to_string(spec.crowd[i])), 0.0);
    } catch (const StoreError& e) {
      std::cerr << "crowddrone simulate: " << e.what() << "\n";
      return 1;
    }
    recorder = std::make_unique<StoreObserver>(*store, run_id);
  }

  const auto t0 = std::chrono::steady_clock::now();
  const sim::SimulationResult r = sim::simulate(scenario, spec, recorder.get());
  const double wall_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (store) {
    store->end_run(run_id, r.simulated_s,
                   r.finished ? rows::RunOutcome::goal : rows::RunOutcome::completed);
    if (!store->flush()) {
      std::cerr << "crowddrone simulate: " << store->path().string()
                << ": not every row was written (" << store->stats().last_error << ")\n";
      return 1;
    }
  }

  const std::string json = sim::to_json(r.metrics);
  std::cout << json << "\n";
  try {
    if (auto out = opts.get("out")) {
      std::ofstream f(*out);
      if (!(f << json << "\n") || !f.flush()) throw std::runtime_error("cannot write " + *out);
    }
    if (auto traj = opts.get("trajectory")) write_trajectory(*traj, r.log);
  } catch (const std::exception& e) {
    std::cerr << "crowddrone simulate: " << e.what() << "\n";
    return 1;
  }

  char summary[512];
  const sim::Metrics& m = r.metrics;
  std::snprintf(summary, sizeof summary,
                "simulate: %s, %s, %s, seed %llu: %.1f s simulated in %.2f s (%.0fx real time); "
                "%d rings, %d collisions%s%s%s\n",
                scenario.name.c_str(), spec.aggregator.c_str(), crowd_spec.c_str(),
                static_cast<unsigned long long>(spec.arena.seed), r.simulated_s, wall_s,
                wall_s > 0 ? r.simulated_s / wall_s : 0.0, m.rings_passed, m.collisions,
                m.positional_error_m ? (", positional error " +
                                        std::to_string(*m.positional_error_m).substr(0, 4) + " m")
                                           .c_str()
                                     : "",
                m.goal_reached ? ", goal reached" : "",
                store ? (", logged as run " + std::to_string(run_id)).c_str() : "");
  std::cerr << summary;
  return 0;
}

}  // namespace crowddrone::server
