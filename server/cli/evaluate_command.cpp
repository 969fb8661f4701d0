// `crowddrone evaluate`: the paper's comparison from simulated crowds, headless,
// with a report of tables and charts.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

#include "server/cli/cli.hpp"
#include "server/lab/report.hpp"

namespace crowddrone::server {

namespace {

std::vector<std::string> split(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream in(s);
  std::string item;
  while (std::getline(in, item, ','))
    if (!item.empty()) out.push_back(item);
  return out;
}

constexpr OptionSpec evaluate_options[] = {
    {"scenarios", "LIST", "names or files (default: every scenario in config/scenarios)"},
    {"aggregators", "LIST", "default mob,leader,majority,borda,weighted-borda,kemeny"},
    {"repeats", "N",
     "runs per scenario and aggregator, same seeds across aggregators (default 10)"},
    {"crowd", "SPEC", "simulated crowd (default human:8)"},
    {"duration", "T", "each run's length (default 5m)"},
    {"seed", "S", "seed of repeat 0; repeat r uses S + r (default 1)"},
    {"sweep", "P=V,...",
     "repeat everything at each value of P: malicious (the fraction of malicious members) or "
     "human.NAME (a human model parameter, e.g. human.turn_tolerance_rad=0.2,0.5,1)"},
    {"flooder", "", "with --sweep malicious=...: add one member voting at the rate limit"},
    {"jobs", "N", "worker processes (default 2: both cores)"},
    {"db", "FILE", "log every run here (default DIR/evaluation.db)"},
    {"out", "DIR", "where report.md, runs.csv and the charts go (required)"},
    {"config-dir", "DIR", "where scenarios/*.json are"},
    {"help", "", "this text"},
};

}  // namespace

int evaluate_command(std::span<const std::string> args) {
  const Options opts(args, evaluate_options);
  if (opts.has("help")) {
    std::cout << "Usage: crowddrone evaluate --out DIR [--scenarios ..] [--aggregators ..] "
                 "[--repeats N]\n          [--crowd SPEC] [--duration T] [--seed S] [--sweep "
                 "P=V,..] [--db FILE]\nRuns the paper's comparison headless and "
                 "writes a report with tables and charts.\n\n"
              << describe(evaluate_options);
    return 0;
  }
  EvalSpec spec;
  if (auto v = opts.get("scenarios")) {
    spec.scenarios = split(*v);
    if (spec.scenarios.empty()) throw UsageError("--scenarios needs at least one name");
  }
  if (auto v = opts.get("aggregators")) spec.aggregators = split(*v);
  for (const std::string& a : spec.aggregators) {
    try {
      agg::make_aggregator(a);
    } catch (const std::invalid_argument& e) {
      throw UsageError(std::string("--aggregators: ") + e.what());
    }
  }
  if (spec.aggregators.empty()) throw UsageError("--aggregators needs at least one name");
  const double repeats = opts.number("repeats", 10);
  if (repeats < 1 || repeats > 10000 || repeats != std::floor(repeats))
    throw UsageError("option '--repeats' expects a whole number 1..10000");
  spec.repeats = static_cast<int>(repeats);
  spec.crowd = opts.get("crowd").value_or("human:8");
  try {
    const sim::CrowdSpec crowd = sim::parse_crowd_spec(spec.crowd);
    if (auto s = opts.get("sweep")) spec.sweep = parse_sweep(*s);
    if (spec.sweep)
      if (std::string why = check_sweep(*spec.sweep, crowd.human); !why.empty())
        throw UsageError(why);
  } catch (const std::invalid_argument& e) {
    throw UsageError(e.what());
  } catch (const std::runtime_error& e) {  // a crowd model file that cannot be read
    throw UsageError(std::string("--crowd: ") + e.what());
  }
  spec.flooder = opts.has("flooder");
  if (spec.flooder && (!spec.sweep || spec.sweep->parameter != "malicious"))
    throw UsageError("--flooder needs --sweep malicious=...");
  spec.duration_s = parse_duration(opts.get("duration").value_or("5m"));
  const double seed = opts.number("seed", 1);
  if (seed < 0 || seed != std::floor(seed)) throw UsageError("option '--seed' expects N >= 0");
  spec.seed = static_cast<std::uint64_t>(seed);
  const double jobs = opts.number("jobs", 2);
  if (jobs < 1 || jobs > 64 || jobs != std::floor(jobs)) throw UsageError("--jobs expects 1..64");
  spec.jobs = static_cast<int>(jobs);
  const std::filesystem::path out = opts.required("out");
  const std::filesystem::path db = opts.get("db").value_or((out / "evaluation.db").string());
  const std::filesystem::path cdir = config_dir(opts);
  try {
    if (spec.scenarios.empty()) spec.scenarios = sim::scenario_names(cdir);
    if (spec.scenarios.empty())
      throw std::runtime_error("no scenarios under " + (cdir / "scenarios").string());
    for (const std::string& s : spec.scenarios) sim::find_scenario(s, cdir);
    std::filesystem::create_directories(out);
  } catch (const std::exception& e) {
    std::cerr << "crowddrone evaluate: " << e.what() << "\n";
    return 1;
  }
  const auto t0 = std::chrono::steady_clock::now();
  std::vector<EvalRun> runs;
  try {
    runs = evaluate(spec, cdir, db, [](int done, int total, double elapsed) {
      const double left = done > 0 ? elapsed / done * (total - done) : 0;
      std::fprintf(stderr, "\revaluate: %d/%d runs, %.0f s elapsed, ~%.0f s left   ", done, total,
                   elapsed, left);
      std::fflush(stderr);
    });
    std::fprintf(stderr, "\n");
    std::ostringstream title;
    title << "CrowdDrone evaluation: " << spec.repeats << " repeats x " << spec.aggregators.size()
          << " aggregators, crowd " << spec.crowd << ", " << spec.duration_s << " s runs"
          << (spec.flooder ? ", with a flooder" : "");
    write_report(runs, out, title.str(), cdir);
  } catch (const std::exception& e) {
    std::cerr << "\ncrowddrone evaluate: " << e.what() << "\n";
    return 1;
  }
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::cerr << "evaluate: " << runs.size() << " runs in " << wall << " s; wrote "
            << (out / "report.md").string() << ", runs.csv and charts; log " << db.string() << "\n";
  return 0;
}

}  // namespace crowddrone::server
