// Batch evaluation: scenarios x aggregators x repeats of headless runs in
// forked worker processes (ODE keeps global state, so threads would not be
// deterministic), with the same seed per repeat across aggregators (a paired
// design), optionally swept over one parameter: the fraction of malicious
// members, or a parameter of the human crowd model. The report (report.hpp)
// turns the runs into tables, tests and charts.
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "sim/simulation.hpp"

namespace crowddrone::server {

/// A sweep: every run repeated at each value of one parameter, "malicious"
/// (the fraction of the crowd made malicious, 0..1) or "human.NAME" (a
/// parameter of the human crowd model, sim::human_parameters()).
struct Sweep {
  std::string parameter;
  std::vector<double> values;
};

struct EvalSpec {
  std::vector<std::string> scenarios;  ///< names or files; empty: every config/scenarios/*.json
  std::vector<std::string> aggregators = {"mob",   "leader",         "majority",
                                          "borda", "weighted-borda", "kemeny"};
  int repeats = 10;
  std::string crowd = "human:8";
  double duration_s = 300;
  std::uint64_t seed = 1;
  std::optional<Sweep> sweep;
  bool flooder = false;      ///< a malicious sweep adds one member voting at the rate limit
  int jobs = 2;              ///< worker processes
  sim::SimulationSpec base;  ///< params and arena settings shared by every run
};

/// One finished run.
struct EvalRun {
  std::string scenario, aggregator, crowd;
  int repeat = 0;
  std::uint64_t seed = 0;
  std::string swept;            ///< the sweep's parameter ("" without a sweep)
  std::optional<double> point;  ///< the sweep's value for this run
  std::int64_t run_id = 0;
  double wall_s = 0;
  sim::Metrics metrics;
  sim::RunLog log;  ///< kept for the first repeat only (charts), empty otherwise
};

/// The crowd of a sweep point: `crowd` with round(fraction * size) members
/// turned malicious (from the end), plus a flooder when asked.
std::string sweep_crowd(const std::string& crowd, double fraction, bool flooder);

/// Parses "malicious=0,0.1,0.5" or "human.turn_tolerance_rad=0.2,0.5,1";
/// throws std::invalid_argument saying what is wrong and what is valid.
Sweep parse_sweep(const std::string& text);

/// Empty when every point of `sweep` gives a valid model from `base` (the
/// model's cross-parameter rules too), else what is wrong with the first that does not.
std::string check_sweep(const Sweep& sweep, const sim::HumanModel& base);

/// A run's crowd model at a sweep point: `base` with the swept human
/// parameter set (unchanged for a malicious sweep or none).
sim::HumanModel swept_model(const sim::HumanModel& base, const std::string& parameter,
                            std::optional<double> value);

/// Runs everything, logging to the database `db` (created if need be);
/// `progress(done, total, elapsed_s)` is called after each run. The runs go to
/// forked worker processes: the caller must not have threads running (a
/// Store open, say) when it calls this.
std::vector<EvalRun> evaluate(const EvalSpec& spec, const std::filesystem::path& config_dir,
                              const std::filesystem::path& db,
                              const std::function<void(int, int, double)>& progress = {});

}  // namespace crowddrone::server
