// The run log in SQLite: every vote (rejected ones with their reason), every
// decision, the weights, the trajectory at the arena's sample rate and every
// event, each row tagged with its run and t.
//
// Workload: a live run appends ~100-20,000 rows a second from the control
// loop and the sessions; nothing reads while it runs. Producers only append
// a typed row (rows.hpp) to an in-memory queue under a mutex; one writer
// thread commits the queue in transactions of at most `chunk_rows` rows
// (WAL, synchronous=NORMAL, prepared statements), at least every 100 ms. A
// failed commit (disk full, I/O error) keeps its rows and retries them, oldest
// first, never redoing a chunk that was committed; only past
// `max_pending_rows`, or when close() gives up on them, are rows dropped, and
// every dropped row is counted. So a database problem never blocks or stops
// the drone.
//
// The writer also checks, before every round, that the file at the path is
// still the one it opened (st_dev, st_ino). When it was deleted or replaced,
// every row this store had written is gone from the log at that path: they
// are counted as lost, and the store is degraded until it writes to the right
// file again (see ensure_file() in store_file.cpp for what it does about it).
//
// The same file keeps a study's log (schema version 2): assignments, their
// phases, the runs they flew in, bans, and the `pay` view over them (see the
// migrations in schema.cpp; study_log.hpp reads them back). And the MTurk log
// (schema version 3): the HITs posted and expired, every requester API call,
// and the payments (mturk_log.hpp reads them back). Payments are not queued:
// write_now() commits each one before it returns, a few a second at most.
//
// A row is dropped for one of four causes, each counted (rows_refused,
// rows_over_limit, rows_given_up, rows_lost), and drop_reason keeps why the
// last ones were. On a disk that stays full, the rows pending at close() are
// given up: only close()'s counts are final. After a failed flush() they are
// still pending, not yet dropped (a report of the counts then said "0
// dropped" for rows that were never written).
//
// Invariants, checked by counts_hold() under the queue's lock:
//   1. rows_queued == rows_written + rows_dropped + pending
//   2. rows_lost <= rows_dropped
//   3. degraded == !error_now.empty()
//   4. rows_dropped == rows_refused + rows_over_limit + rows_given_up + rows_lost
#pragma once

#include <condition_variable>
#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "server/store/rows.hpp"
#include "server/store/schema.hpp"
#include "server/store/sqlite.hpp"
#include "sim/arena.hpp"
#include "sim/run_log.hpp"

namespace crowddrone::server {

struct RunInfo {
  std::string scenario;
  std::string aggregator;
  std::string params_json;  ///< run_params.hpp's encode(): window, alpha, w0, hold, speeds, ...
  std::int64_t seed = 0;
  std::string mode = "live";  ///< "live" or "simulated"
};

struct StoreStats {
  std::uint64_t rows_queued = 0;   ///< rows handed to the store (every append, every write_now
                                   ///< that returned)
  std::uint64_t rows_written = 0;  ///< rows committed to the file now at path()
  /// Rows that are not in the log for good: over the pending limit, refused
  /// by the schema, given up on at close(), or lost with the file (rows_lost).
  std::uint64_t rows_dropped = 0;
  std::uint64_t rows_lost = 0;  ///< of rows_dropped: committed to a file later deleted or replaced
  std::uint64_t rows_refused = 0;     ///< of rows_dropped: refused by the schema (a constraint)
  std::uint64_t rows_over_limit = 0;  ///< of rows_dropped: past max_pending_rows, or after close()
  /// Of rows_dropped: still pending when close() gave up on them, the commits
  /// failing (a full disk, an I/O error, the file replaced).
  std::uint64_t rows_given_up = 0;
  std::uint64_t failed_commits = 0;   ///< rounds that failed (one per retry, 100 ms apart)
  std::uint64_t commits = 0;          ///< transactions committed
  std::uint64_t files_recreated = 0;  ///< times the file was recreated after it was deleted
  std::size_t pending = 0;            ///< queued or being retried
  bool degraded = false;   ///< true while commits fail or the file is not ours; false after a
                           ///< successful commit to the file at path()
  std::string error_now;   ///< why the store is degraded; empty when healthy
  std::string last_error;  ///< the last failure, kept after recovery (also refused rows)
  /// Why rows were last dropped (the full disk that kept them out, the
  /// refusal, ...); empty while none was.
  std::string drop_reason;
};

/// What rows_dropped is made of, for a log line: the causes that dropped
/// rows, then drop_reason ("1500 given up at close; last reason: 1500 rows
/// not written at close: log.db: step: database or disk is full"). Empty
/// when none was dropped.
std::string describe_drops(const StoreStats& stats);

class Store {
 public:
  /// Rows per transaction: a retry redoes at most this many rows.
  static constexpr std::size_t chunk_rows = 4096;

  /// Opens (creating or migrating) the database. Throws StoreError with a
  /// clear reason when it cannot be opened or written (read-only path,
  /// missing directory, not a database, full disk).
  /// `max_page_count` > 0 caps the file's size in pages (SQLite's
  /// max_page_count): past it writes fail as on a full disk.
  explicit Store(const std::filesystem::path& file, std::size_t max_pending_rows = 4'000'000,
                 std::int64_t max_page_count = 0);
  ~Store();  // close()
  Store(const Store&) = delete;
  Store& operator=(const Store&) = delete;

  /// Inserts a run row at once and returns its id. Throws StoreError when it
  /// cannot (full disk, the file replaced under the store).
  std::int64_t begin_run(const RunInfo& info);

  /// The value kept in meta for `key`; when there is none, a new random one
  /// (32 bytes from OpenSSL's RAND_bytes, as 64 lowercase hex digits), written
  /// at once like begin_run. Every call, and every later Store on the file,
  /// returns the same value; a file recreated after it was deleted gets it
  /// back. Throws StoreError when it cannot read or write it, or when the
  /// random generator fails.
  std::string secret(const std::string& key);

  /// Writes one row at once, from any thread, on the store's connection (the
  /// statement the writer uses for its kind), in a transaction of its own:
  /// when it returns the row is committed, and in the file (WAL,
  /// synchronous=NORMAL: a commit survives the process being killed, though
  /// not the machine losing power), where another connection sees it. Counted
  /// in rows_queued and rows_written. Throws StoreError, writing nothing and
  /// counting nothing, when it cannot: a full disk, the file replaced under
  /// the store, the store closed. A row the schema refuses throws too. A file
  /// deleted under the store is first recreated, as for begin_run.
  /// Blocks while the writer commits a chunk (up to chunk_rows rows).
  /// Not ordered against append(): rows queued earlier may still be pending,
  /// and may reach the file after this one. For what must be in the file
  /// before the program goes on: payments, before and after each call.
  void write_now(const rows::Row& row);

  /// Queues a row, from any thread, without blocking on the database;
  /// committed within ~100 ms. Past max_pending_rows pending, or after
  /// close(), the row is dropped and counted.
  void append(rows::Row row);

  // Thin wrappers over append(), building the typed row.
  /// Queues the run's end: duration and outcome.
  void end_run(std::int64_t run, double duration_s, rows::RunOutcome outcome);
  void worker(std::int64_t run, std::int64_t worker, const std::string& name,
              const std::string& kind, double joined_t);
  void worker_left(std::int64_t run, std::int64_t worker, double left_t);
  void vote(std::int64_t run, double t, std::int64_t worker, agg::Action action, bool accepted,
            const std::string& reason = {});
  void decision(std::int64_t run, double t, agg::Decision d);
  void weight(std::int64_t run, double t, std::int64_t worker, double weight, bool leader);
  void sample(std::int64_t run, const sim::Sample& s);
  void event(std::int64_t run, const sim::Event& e);

  /// Blocks until every row queued before the call is committed, or until
  /// five rounds in a row have failed. Returns true only when every row
  /// queued so far is in the file (none pending, dropped or lost). A failed
  /// flush drops nothing: the rows it could not write are still pending.
  bool flush();
  /// Flushes, stops the writer (after three more failed rounds, the rows
  /// still pending are dropped, counted in rows_given_up) and closes the
  /// file. Returns the final counts (pending is 0: every row queued is
  /// written or dropped); later appends are dropped, counted. Idempotent.
  StoreStats close();
  StoreStats stats() const;
  /// Changes the file's size limit in pages (<= 0: no limit). For tests: a
  /// full disk that frees up.
  void set_max_page_count(std::int64_t pages);
  const std::filesystem::path& path() const { return path_; }

 private:
  struct Db;
  struct Chunk;
  static std::unique_ptr<Db> open_db(const std::filesystem::path& file,
                                     std::int64_t max_page_count);
  void writer_loop();
  Chunk commit(const rows::Row* first, std::size_t count);
  bool ensure_file(std::string& error);
  bool file_is_ours();
  void give_up_file();
  void close_orphan();
  bool counts_hold() const;
  // What drop_reason is about (over_limit and closed both count in rows_over_limit).
  enum class Drop { none, refused, over_limit, closed, given_up, lost };
  void note_drop(Drop cause, std::string reason);

  const std::filesystem::path path_;
  const std::size_t max_pending_;

  // The connection's side, guarded by db_mutex_ (writer, begin_run, secret, write_now, close).
  std::mutex db_mutex_;
  std::unique_ptr<Db> db_;                      // null while the file at path_ is not ours
  std::vector<rows::RunStart> runs_;            // this store's runs, for a recreated file
  std::map<std::string, std::string> secrets_;  // secret()'s values, for a recreated file
  std::int64_t max_page_count_;
  std::string orphan_note_;  // what happened to the file we had open

  // The queue's side, guarded by mutex_. Lock order: db_mutex_, then mutex_.
  mutable std::mutex mutex_;
  std::condition_variable wake_, flushed_;
  std::vector<rows::Row> queue_;
  std::uint64_t queued_seq_ = 0;   // rows that entered the queue
  std::uint64_t settled_seq_ = 0;  // of those, committed or dropped by the writer (in order)
  std::size_t in_flight_ = 0;      // rows the writer holds (committing, or retrying)
  bool stopping_ = false;
  bool writer_exited_ = false;
  StoreStats stats_;
  Drop last_drop_ = Drop::none;  // drop_reason's cause
  std::thread writer_;
};

/// `bytes` random bytes from OpenSSL, as lowercase hex (secrets, codes,
/// tokens). Throws StoreError when the generator fails.
std::string random_hex(std::size_t bytes);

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
