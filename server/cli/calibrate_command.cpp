// `crowddrone calibrate`: the human crowd model fitted to recorded crowds
// (server/lab/calibration.hpp), written as a model file that
// `--crowd human@FILE:N` flies.
#include <fstream>
#include <iostream>
#include <sstream>

#include "server/cli/cli.hpp"
#include "server/lab/calibration.hpp"
#include "server/store/log_reader.hpp"

namespace crowddrone::server {

namespace {
constexpr OptionSpec calibrate_options[] = {
    {"db", "FILE", "a CrowdDrone log: a live study's, or simulated runs (required)"},
    {"run", "N,N,...", "the runs to fit (default: every run in the file)"},
    {"out", "FILE", "the model file to write (required)"},
    {"pause-threshold", "S", "a longer gap between two votes is a pause (default 4)"},
    {"config-dir", "DIR", "where scenarios/*.json are"},
    {"help", "", "this text"},
};

std::vector<std::int64_t> parse_runs(const std::string& text) {
  std::vector<std::int64_t> out;
  std::stringstream in(text);
  for (std::string item; std::getline(in, item, ',');) {
    std::size_t used = 0;
    long long v = 0;
    try {
      v = std::stoll(item, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used == 0 || used != item.size() || v < 1)
      throw UsageError("option '--run' expects run ids N,N,... (N >= 1), got '" + item + "'");
    out.push_back(v);
  }
  if (out.empty()) throw UsageError("option '--run' expects at least one run id");
  return out;
}
}  // namespace

int calibrate_command(std::span<const std::string> args) {
  const Options opts(args, calibrate_options);
  if (opts.has("help")) {
    std::cout << "Usage: crowddrone calibrate --db FILE [--run N,N,...] --out model.json\n"
                 "Fits the human crowd model to the recorded members' votes and prints the fit "
                 "with its intervals;\nthe model file it writes is flown by --crowd "
                 "human@model.json:N.\n\n"
              << describe(calibrate_options);
    return 0;
  }
  const std::string db = opts.required("db");
  const std::string out = opts.required("out");
  CalibrateOptions options;
  options.pause_threshold_s = opts.number("pause-threshold", 4.0);
  if (!(options.pause_threshold_s >= 0.5 && options.pause_threshold_s <= 600))
    throw UsageError("option '--pause-threshold' expects seconds in [0.5, 600]");
  const std::vector<std::int64_t> wanted =
      opts.has("run") ? parse_runs(*opts.get("run")) : std::vector<std::int64_t>{};
  try {
    const std::vector<std::int64_t> ids = wanted.empty() ? list_runs(db) : wanted;
    if (ids.empty()) throw StoreError(db + ": no runs");
    std::vector<sim::Scenario> scenarios;
    scenarios.reserve(ids.size());
    std::vector<CalibrationRun> runs;
    for (std::int64_t id : ids) {
      StoredRun run = load_run(db, id);
      scenarios.push_back(sim::find_scenario(run.scenario, config_dir(opts)));
      runs.push_back({std::move(run), nullptr});
    }
    for (std::size_t i = 0; i < runs.size(); ++i) runs[i].scenario = &scenarios[i];
    std::string what = db + " runs ";
    for (std::size_t i = 0; i < ids.size(); ++i) what += (i ? "," : "") + std::to_string(ids[i]);
    const Calibration c = calibrate(runs, options);
    std::ofstream file(out);
    file << to_json(c, what).dump(2) << "\n";
    if (!file.flush()) throw std::runtime_error(out + ": cannot write");
    std::cout << describe(c) << "\nwrote " << out << "\n";
  } catch (const std::exception& e) {
    std::cerr << "crowddrone calibrate: " << e.what() << "\n";
    return 1;
  }
  return 0;
}

}  // namespace crowddrone::server
