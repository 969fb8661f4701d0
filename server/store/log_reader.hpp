// Reads runs back from a SQLite log (live or simulated) into the records the
// metrics are computed from, so that `report` and `replay` work on any log.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "server/store/store.hpp"
#include "sim/run_log.hpp"

namespace crowddrone::server {

struct StoredRun {
  std::int64_t id = 0;
  std::string scenario, aggregator, params_json, mode, outcome;
  std::int64_t seed = 0;
  double duration_s = 0;  ///< from the run row, or the last sample when it never ended
  sim::RunLog log;
};

/// The ids of every run in the file, in order. Throws StoreError.
std::vector<std::int64_t> list_runs(const std::filesystem::path& db);

/// One run with all its rows. Throws StoreError naming the file (and the run
/// when it does not exist).
StoredRun load_run(const std::filesystem::path& db, std::int64_t id);

}  // namespace crowddrone::server
