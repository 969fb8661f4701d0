// The runs of a log as the dashboard's runs list and run report show them:
// every run with its six metrics (computed from its rows, as `report` does),
// the means with 95% intervals by scenario and aggregator (the paper's
// Figure 3), and one run's trajectory, votes, decisions and events (its map
// and Figure 4). The geometry of a scenario as the page's maps draw it.
//
// Workload: a study's tens of runs of up to ~10^5 rows each. A run that has
// ended is read once and its row kept; one not ended is read again at most
// every 5 s. It runs on an io thread: a long log costs one read per run.
#pragma once

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <functional>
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
/// A box's footprint {x0, y0, x1, y1} (a wall on the maps).
nlohmann::json box_json(const sim::Box& box);
/// The paper's six metrics by key (null where empty).
nlohmann::json metrics_json(const sim::Metrics& metrics);
/// [{key, title, unit}] of the six.
nlohmann::json metric_list();

class RunCatalog {
 public:
  /// `scenario` finds a scenario by name (the process's, loaded once).
  RunCatalog(std::filesystem::path db,
             std::function<const sim::Scenario&(const std::string&)> scenario);

  /// {metrics, runs, summary} (GET /api/admin/runs). Throws StoreError.
  nlohmann::json list();
  /// {run, scenario, trajectory, walls, votes, decisions, events, members,
  /// leaders, figure4} (GET /api/admin/run?id=N). Throws StoreError for an
  /// unknown run.
  nlohmann::json detail(std::int64_t id);
  /// Whether the log has run `id` (false when there is no log yet).
  bool has(std::int64_t id);

 private:
  std::filesystem::path db_;
  std::function<const sim::Scenario&(const std::string&)> scenario_;
  std::mutex mutex_;
  std::map<std::int64_t, nlohmann::json> ended_;  // rows of runs that have ended
  static constexpr std::chrono::seconds open_for{5};
  std::map<std::int64_t, std::pair<std::chrono::steady_clock::time_point, nlohmann::json>>
      open_;  // rows of runs not ended, as of when they were read
};

}  // namespace crowddrone::server::admin
