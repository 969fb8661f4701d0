// The run log in SQLite: every vote (rejected ones with their reason), every
// decision, the weights, the trajectory at the arena's sample rate and every
// event, each row tagged with its run and t.
//
// Workload: a live run appends ~100-20,000 rows a second from the control
// loop and the sessions; nothing reads while it runs. Producers only append
// to an in-memory queue under a mutex; one writer thread commits the queue in
// batched transactions (WAL, prepared statements) at least every 100 ms. A
// failed commit (disk full, I/O error) keeps its rows and retries; only past
// `max_pending_rows` are rows dropped, and every dropped row is counted. So a
// database problem never blocks or stops the drone.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <mutex>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "sim/arena.hpp"
#include "sim/run_log.hpp"

struct sqlite3;

namespace crowddrone::server {

struct StoreError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

/// The schema version this program writes (PRAGMA user_version).
inline constexpr int schema_version = 1;

struct RunInfo {
  std::string scenario;
  std::string aggregator;
  std::string params_json;  ///< window, alpha, w0, hold, speeds, dt, crowd...
  std::int64_t seed = 0;
  std::string mode = "live";  ///< "live" or "simulated"
};

/// A run's parameters as runs.params stores them (what replay reads back):
/// window, alpha, w0, hold, speeds, dt, sample rate and the crowd, plus
/// `extra` fields (already JSON: "\"repeat\":3").
std::string run_params_json(const agg::Params& p, const sim::ArenaConfig& a,
                            const std::string& crowd, const std::string& extra = {});

struct StoreStats {
  std::uint64_t rows_written = 0;
  std::uint64_t rows_dropped = 0;  ///< lost for good (queue over its limit)
  std::uint64_t failed_commits = 0;
  std::uint64_t commits = 0;
  std::size_t pending = 0;  ///< queued or being retried
  std::string last_error;
};

class Store {
 public:
  /// Opens (creating or migrating) the database. Throws StoreError with a
  /// clear reason when it cannot be opened or written (read-only path,
  /// missing directory, not a database, full disk).
  /// `max_page_count` > 0 caps the file's size in pages (SQLite's
  /// max_page_count): past it writes fail as on a full disk.
  explicit Store(const std::filesystem::path& file, std::size_t max_pending_rows = 4'000'000,
                 std::int64_t max_page_count = 0);
  ~Store();  // flushes everything queued, then stops the writer
  Store(const Store&) = delete;
  Store& operator=(const Store&) = delete;

  /// Inserts a run row at once and returns its id.
  std::int64_t begin_run(const RunInfo& info);
  /// Queues the run's end: duration and outcome ("completed", "goal", "stopped", ...).
  void end_run(std::int64_t run, double duration_s, const std::string& outcome);

  // Appends, from any thread; committed within ~100 ms.
  void worker(std::int64_t run, std::int64_t worker, const std::string& name,
              const std::string& kind, double joined_t);
  void worker_left(std::int64_t run, std::int64_t worker, double left_t);
  void vote(std::int64_t run, double t, std::int64_t worker, agg::Action action, bool accepted,
            const std::string& reason = {});
  void decision(std::int64_t run, double t, agg::Decision d);
  void weight(std::int64_t run, double t, std::int64_t worker, double weight, bool leader);
  void sample(std::int64_t run, const sim::Sample& s);
  void event(std::int64_t run, const sim::Event& e);

  /// Blocks until every row queued before the call is committed (or failed
  /// for good). Returns false when some could not be written.
  bool flush();
  StoreStats stats() const;
  const std::filesystem::path& path() const { return path_; }

 private:
  struct Row;
  void push(Row row);
  void writer_loop();
  bool commit(std::vector<Row>& batch);

  std::filesystem::path path_;
  std::size_t max_pending_;
  struct Db;
  std::unique_ptr<Db> db_;

  std::mutex db_mutex_;       // one user of the connection at a time (writer, begin_run)
  std::string commit_error_;  // guarded by db_mutex_
  mutable std::mutex mutex_;  // the queue and the counters
  std::condition_variable wake_, flushed_;
  std::vector<Row> queue_;
  std::uint64_t queued_seq_ = 0;     // rows ever queued
  std::uint64_t committed_seq_ = 0;  // rows committed or dropped
  bool stopping_ = false;
  std::size_t in_flight_ = 0;  // rows the writer holds (committing, or retrying after a failure)
  StoreStats stats_;
  std::thread writer_;
};

/// Records an arena's votes, decisions, samples and events into a store.
class StoreObserver final : public sim::ArenaObserver {
 public:
  StoreObserver(Store& store, std::int64_t run) : store_(store), run_(run) {}
  void on_vote(const sim::VoteRecord& v) override;
  void on_decision(const sim::DecisionRecord& d) override;
  void on_sample(const sim::Sample& s) override;
  void on_event(const sim::Event& e) override;
  void on_weights(double t_s, const agg::Snapshot& snapshot) override;

 private:
  Store& store_;
  std::int64_t run_;
};

}  // namespace crowddrone::server
