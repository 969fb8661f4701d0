// The evaluation report: report.md with the paper's six metrics per
// aggregator and scenario (means with 95% intervals, pairwise Welch t-tests at
// a Bonferroni-corrected level), runs.csv with one row per run, and PNG
// charts (Figure 3 bars, trajectories, the Figure 4 timeline, sweep lines).
#pragma once

#include <filesystem>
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
};
const std::vector<MetricInfo>& paper_metrics();
/// The paper metric with this key. Throws std::out_of_range for an unknown key.
const MetricInfo& paper_metric(std::string_view key);

/// Writes report.md, runs.csv and the PNG charts into `dir` (created).
/// `title` heads the report. Throws std::runtime_error when a file cannot be written.
void write_report(const std::vector<EvalRun>& runs, const std::filesystem::path& dir,
                  const std::string& title, const std::filesystem::path& config_dir);

}  // namespace crowddrone::server
