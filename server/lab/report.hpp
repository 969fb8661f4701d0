// The evaluation report: report.md with the paper's six metrics per
// aggregator and scenario (means with 95% intervals, pairwise Welch t-tests at
// a Bonferroni-corrected level), the paper's findings judged at every sweep
// point, runs.csv with one row per run, and PNG charts (Figure 3 bars,
// trajectories, the Figure 4 timeline, sweep lines).
#pragma once

#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "server/lab/evaluation.hpp"

namespace crowddrone::server {

/// The six metrics of the paper and how the report names them.
struct MetricInfo {
  const char* key;
  const char* title;
  const char* unit;
  std::optional<double> (*get)(const sim::Metrics&);
  /// A run without a value did worse than any value (it is censored: fewer
  /// than two rings passed, a wall never reacted to), where other runs of
  /// its scenario have values: ranked behind them, not left out, and judged
  /// by a rank test (lower is better for both such metrics).
  bool censored = false;
};
const std::vector<MetricInfo>& paper_metrics();
/// The paper metric with this key. Throws std::out_of_range for an unknown key.
const MetricInfo& paper_metric(std::string_view key);

/// One of the paper's findings (section 5.3) as a test on the runs: the
/// subject does better than every rival on the metric.
struct Finding {
  const char* claim;
  const char* metric;  ///< a paper_metrics() key
  const char* subject;
  bool lower_is_better;
  std::vector<std::string> rivals;
};
/// Borda fastest between rings; Borda least stationary; Majority most
/// precise (than Leader and Borda: the paper found Mob more precise still);
/// Leader most inactive; Leader fewest inputs; Borda fastest to react; Mob
/// next (faster than Majority and Leader). Rivals are the paper's four
/// aggregators only.
const std::vector<Finding>& paper_findings();

enum class Verdict { holds, reversed, not_significant, not_applicable };
std::string_view to_string(Verdict v);

/// `f` judged on each aggregator's values of its metric: holds when the
/// subject is significantly better than every rival (p < alpha), reversed
/// when some rival is significantly better than the subject, not significant
/// otherwise; not applicable without the subject, without a rival, or with
/// fewer than two values on a side of any comparison. The test is Welch's
/// on the means, or for a censored metric Mann-Whitney's on the ranks, where
/// a censored run is +infinity.
Verdict judge(const Finding& f, const std::map<std::string, std::vector<double>>& values,
              double alpha);

/// Writes report.md, runs.csv and the PNG charts into `dir` (created).
/// `title` heads the report. Throws std::runtime_error when a file cannot be written.
void write_report(const std::vector<EvalRun>& runs, const std::filesystem::path& dir,
                  const std::string& title, const std::filesystem::path& config_dir);

}  // namespace crowddrone::server
