// `crowddrone report`: the metrics, tables and charts of any stored log,
// live human runs included.
#include <unistd.h>

#include <fstream>
#include <iostream>
#include <map>

#include "server/cli/cli.hpp"
#include "server/lab/replay.hpp"
#include "server/lab/report.hpp"
#include "server/store/log_reader.hpp"
#include "server/store/run_params.hpp"

namespace crowddrone::server {

namespace {
constexpr OptionSpec report_options[] = {
    {"db", "FILE", "a CrowdDrone log (required)"},
    {"run", "N", "one run"},
    {"all", "", "every run (the default)"},
    {"out", "DIR", "write report.md, runs.csv and charts there (default: print report.md)"},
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
      // A swept run says so in its parameters (older logs: "malicious" alone).
      const RunParams params = decode(s.params_json);
      const nlohmann::json& sweep =
          params.extra.contains("sweep") ? params.extra["sweep"] : nlohmann::json();
      if (sweep.is_object() && sweep.value("parameter", "").size() > 0 && sweep.contains("value") &&
          sweep["value"].is_number()) {
        r.swept = sweep["parameter"].get<std::string>();
        r.point = sweep["value"].get<double>();
      } else if (params.extra.contains("malicious") && params.extra["malicious"].is_number() &&
                 params.extra["malicious"].get<double>() >= 0) {
        r.swept = "malicious";
        r.point = params.extra["malicious"].get<double>();
      }
      r.crowd = params.crowd;
      const std::string group = s.scenario + "/" + s.aggregator + "/" + r.swept + "/" +
                                (r.point ? std::to_string(*r.point) : std::string());
      r.repeat = seen[group]++;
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

}  // namespace crowddrone::server
