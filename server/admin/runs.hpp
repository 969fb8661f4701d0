// The runs of a log as the dashboard's runs list and run report show them:
// every run with its six metrics (computed from its rows, as `report` does),
// the means with 95% intervals by scenario and aggregator (the paper's
// Figure 3), and one run's trajectory, votes, decisions and events (its map
// and Figure 4). The geometry of a scenario as the page's maps draw it.
//
// Workload: a study's tens of runs of up to ~10^5 rows each. A run that has
// ended is read once and its row kept; the run being flown is read afresh.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>

#include "sim/metrics.hpp"
#include "sim/scenario.hpp"

namespace crowddrone::server::admin {

/// The geometry the page's maps draw (interior, rings, path, start, goal, triggers).
nlohmann::json scenario_json(const sim::Scenario& scenario);
/// The paper's six metrics by key (null where empty).
nlohmann::json metrics_json(const sim::Metrics& metrics);
/// [{key, title, unit}] of the six.
nlohmann::json metric_list();

class RunCatalog {
 public:
  RunCatalog(std::filesystem::path db, std::filesystem::path config_dir);

  /// {metrics, runs, summary} (GET /api/admin/runs). Throws StoreError.
  nlohmann::json list();
  /// {run, scenario, trajectory, walls, votes, decisions, events, members,
  /// figure4} (GET /api/admin/run?id=N). Throws StoreError for an unknown run.
  nlohmann::json detail(std::int64_t id);
  /// Whether the log has run `id` (false when there is no log yet).
  bool has(std::int64_t id);
  /// A scenario by name, loaded once. Throws ScenarioError.
  const sim::Scenario& scenario(const std::string& name);

 private:
  std::filesystem::path db_, config_dir_;
  std::mutex mutex_;
  std::map<std::string, std::unique_ptr<sim::Scenario>> scenarios_;
  std::map<std::int64_t, nlohmann::json> ended_;  // rows of runs that have ended
  struct Row;
};

}  // namespace crowddrone::server::admin
