// `crowddrone evaluate`, `crowddrone report` and `crowddrone replay`: the
// paper's comparison from simulated crowds, from any stored log, and a stored
// crowd's votes through another aggregator.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

#include "server/cli.hpp"
#include "server/evaluation.hpp"
#include "server/log_reader.hpp"
#include "server/replay.hpp"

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
    {"scenarios", "LIST", "default figure-of-eight,dynamic-blocked-path"},
    {"aggregators", "LIST", "default mob,leader,majority,borda,weighted-borda"},
    {"repeats", "N",
     "runs per scenario and aggregator, same seeds across aggregators (default 10)"},
    {"crowd", "SPEC", "simulated crowd (default human:8)"},
    {"duration", "T", "each run's length (default 5m)"},
    {"seed", "S", "seed of repeat 0; repeat r uses S + r (default 1)"},
    {"sweep", "malicious=F,...", "repeat everything with these fractions of malicious members"},
    {"flooder", "", "with --sweep: add one member voting at the rate limit"},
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
                 "malicious=0,0.1,..] [--db FILE]\nRuns the paper's comparison headless and "
                 "writes a report with tables and charts.\n\n"
              << describe(evaluate_options);
    return 0;
  }
  EvalSpec spec;
  if (auto v = opts.get("scenarios")) spec.scenarios = split(*v);
  if (auto v = opts.get("aggregators")) spec.aggregators = split(*v);
  for (const std::string& a : spec.aggregators) {
    try {
      agg::make_aggregator(a);
    } catch (const std::invalid_argument& e) {
      throw UsageError(std::string("--aggregators: ") + e.what());
    }
  }
  if (spec.scenarios.empty() || spec.aggregators.empty())
    throw UsageError("--scenarios and --aggregators need at least one name each");
  const double repeats = opts.number("repeats", 10);
  if (repeats < 1 || repeats > 10000 || repeats != std::floor(repeats))
    throw UsageError("option '--repeats' expects a whole number 1..10000");
  spec.repeats = static_cast<int>(repeats);
  spec.crowd = opts.get("crowd").value_or("human:8");
  try {
    sim::parse_crowd(spec.crowd);
    if (auto s = opts.get("sweep")) spec.malicious = parse_sweep(*s);
  } catch (const std::invalid_argument& e) {
    throw UsageError(e.what());
  }
  spec.flooder = opts.has("flooder");
  if (spec.flooder && spec.malicious.empty()) throw UsageError("--flooder needs --sweep");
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

namespace {
constexpr OptionSpec report_options[] = {
    {"db", "FILE", "a CrowdDrone log (required)"},
    {"run", "N", "one run"},
    {"all", "", "every run (the default)"},
    {"out", "DIR", "write report.md, runs.csv and charts there (default: print report.md)"},
    {"config-dir", "DIR", "where scenarios/*.json are"},
    {"help", "", "this text"},
};
constexpr OptionSpec replay_options[] = {
    {"db", "FILE", "a CrowdDrone log (required)"},
    {"run", "N", "the run whose votes to replay (required)"},
    {"aggregator", "A", "the aggregator to replay them through (default: the run's own)"},
    {"config-dir", "DIR", "where scenarios/*.json are"},
    {"help", "", "this text"},
};
}  // namespace

int report_command(std::span<const std::string> args) {
  const Options opts(args, report_options);
  if (opts.has("help")) {
    std::cout << "Usage: crowddrone report --db FILE [--run N | --all] [--out DIR]\n"
                 "The metrics, tables and charts of any log, live human runs included.\n\n"
              << describe(report_options);
    return 0;
  }
  const std::string db = opts.required("db");
  if (opts.has("run") && opts.has("all")) throw UsageError("give --run N or --all, not both");
  const std::filesystem::path cdir = config_dir(opts);
  try {
    std::vector<std::int64_t> ids;
    if (opts.has("run"))
      ids = {static_cast<std::int64_t>(opts.number("run", 0))};
    else
      ids = list_runs(db);
    if (ids.empty()) throw StoreError(db + ": no runs");
    std::vector<EvalRun> runs;
    std::map<std::string, int> seen;  // the first run of each group gets the charts
    for (std::int64_t id : ids) {
      StoredRun s = load_run(db, id);
      const sim::Scenario sc = sim::find_scenario(s.scenario, cdir);
      EvalRun r;
      r.scenario = s.scenario;
      r.aggregator = s.aggregator;
      r.seed = static_cast<std::uint64_t>(s.seed);
      r.run_id = s.id;
      r.repeat = seen[s.scenario + "/" + s.aggregator]++;
      r.metrics = sim::compute_metrics(sc, spec_of(s).arena.hold_s, s.duration_s, s.log);
      if (r.repeat == 0) r.log = std::move(s.log);
      runs.push_back(std::move(r));
    }
    std::filesystem::path out;
    const bool print = !opts.has("out");
    out = print ? std::filesystem::temp_directory_path() /
                      ("crowddrone-report-" + std::to_string(::getpid()))
                : std::filesystem::path(*opts.get("out"));
    write_report(runs, out, "CrowdDrone report: " + db, cdir);
    if (print) {
      std::ifstream in(out / "report.md");
      std::cout << in.rdbuf();
      std::filesystem::remove_all(out);
    } else {
      std::cerr << "report: " << runs.size() << " runs; wrote " << (out / "report.md").string()
                << "\n";
    }
  } catch (const std::exception& e) {
    std::cerr << "crowddrone report: " << e.what() << "\n";
    return 1;
  }
  return 0;
}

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
