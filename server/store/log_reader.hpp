// Reads runs back from a SQLite log (live or simulated) into the records the
// metrics are computed from, so that `report` and `replay` work on any log.
//
// Workload: one run at a time, read once, in rowid order (the order the
// store committed them); tens of thousands of rows a run.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "server/store/sqlite.hpp"
#include "server/store/store.hpp"  // callers use the store with the reader
#include "sim/run_log.hpp"

namespace crowddrone::server {

struct StoredRun {
  std::int64_t id = 0;
  std::string scenario, aggregator, params_json, mode, outcome;
  std::int64_t seed = 0;
  double duration_s = 0;  ///< from the run row, or the last sample when it never ended
  sim::RunLog log;
  /// Events of kinds the simulator does not know (aggregator_switched, ...),
  /// by kind: how many were left out of `log.events`.
  std::map<std::string, int> skipped_events;
  /// Each member's video lag as its page reported it (video_lag, joined to
  /// the run's workers by name): the median of its rows' p50, in seconds.
  /// Empty for a simulated run, a log from before schema 6, or pages that
  /// reported none.
  std::map<agg::MemberId, double> view_delay_s;
};

/// The ids of every run in the file, in order. Throws StoreError.
std::vector<std::int64_t> list_runs(const std::filesystem::path& db);

/// One run with all its rows. Throws StoreError naming the file (and the run
/// when it does not exist).
StoredRun load_run(const std::filesystem::path& db, std::int64_t id);

/// Where a reading of a run stopped: the last rowid read from each table.
struct RunCursor {
  std::int64_t votes = 0, decisions = 0, trajectory = 0, events = 0;
};

/// A read-only connection on a log (for reading a run as it is written).
/// Throws StoreError when the file does not exist.
sqlite::Connection open_run_log(const std::filesystem::path& db);
/// Fills the run row's fields of `into` (not its log); false when there is no such run.
bool read_run(sqlite::Connection& c, std::int64_t id, StoredRun& into);
/// Appends to `into.log` the run's rows committed after `cursor` and moves
/// the cursor past them: called again, it reads only what is new (the
/// dashboard follows the run being flown this way). Throws StoreError.
void read_run_rows(sqlite::Connection& c, std::int64_t id, RunCursor& cursor, StoredRun& into);

}  // namespace crowddrone::server
