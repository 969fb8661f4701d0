// The run log's writer (store.hpp): opening the file, the queue, the writer
// thread and its chunked commits (the schema is schema.cpp's, the file guard
// store_file.cpp's).
#include "server/store/store.hpp"

#include <pthread.h>

#include <openssl/rand.h>
#include <sqlite3.h>

#include <array>
#include <cassert>
#include <chrono>
#include <ctime>
#include <optional>
#include <string_view>
#include <system_error>
#include <type_traits>
#include <utility>
#include <variant>

#include "server/store/run_params.hpp"
#include "server/store/schema.hpp"
#include "server/store/store_db.hpp"

namespace crowddrone::server {

using namespace store_detail;  // and fs = std::filesystem

namespace {

std::string utc_now() {
  const std::time_t now = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&now, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

/// The table a row writes (the word after INTO or UPDATE in its SQL), for errors.
std::string table_of(const rows::Row& row) {
  const std::string_view sql =
      std::visit([](const auto& r) { return std::decay_t<decltype(r)>::sql; }, row);
  for (const std::string_view verb : {std::string_view("INTO "), std::string_view("UPDATE ")})
    if (const std::size_t at = sql.find(verb); at != std::string_view::npos) {
      const std::string_view rest = sql.substr(at + verb.size());
      return std::string(rest.substr(0, rest.find(' ')));
    }
  return "the log";
}

/// Why a write failed: `e`'s message, with the system's reason when SQLite
/// reports an I/O error ("disk I/O error (File too large)" past RLIMIT_FSIZE,
/// where SQLite's own words do not say the disk is full). Only for
/// SQLITE_IOERR: SQLite keeps the system's errno for no other code.
std::string failure_text(const StoreError& e, const sqlite::Connection& c) {
  std::string text = e.what();
  if ((e.code & 0xff) == SQLITE_IOERR)
    if (const int err = sqlite3_system_errno(c.get()); err != 0)
      text += " (" + std::generic_category().message(err) + ")";
  return text;
}

template <std::size_t... I>
std::array<sqlite::Statement, sizeof...(I)> prepare_inserts(sqlite::Connection& c,
                                                            std::index_sequence<I...> /*kinds*/) {
  return {c.prepare(std::variant_alternative_t<I, rows::Row>::sql, /*persistent=*/true)...};
}

}  // namespace

namespace store_detail {

std::optional<std::string> meta_value(sqlite::Connection& c, const std::string& key) {
  sqlite::Statement s = c.prepare("SELECT value FROM meta WHERE key = ?");
  s.bind(1, key);
  if (!s.step()) return std::nullopt;
  return s.text(0);
}

void put_meta(sqlite::Connection& c, const std::string& key, const std::string& value,
              bool replace) {
  sqlite::Statement s =
      c.prepare(replace ? "INSERT OR REPLACE INTO meta (key, value) VALUES (?, ?)"
                        : "INSERT OR IGNORE INTO meta (key, value) VALUES (?, ?)");
  s.bind(1, key);
  s.bind(2, value);
  s.step();
}

}  // namespace store_detail

/// One transaction's outcome.
struct Store::Chunk {
  bool ok = false;
  std::size_t refused = 0;  // rows the schema refused (dropped, the rest committed)
  std::string error;        // why it failed, or the last refusal
};

std::unique_ptr<Store::Db> Store::open_db(const fs::path& file, std::int64_t max_page_count) {
  const std::string where = file.string() + ": ";
  sqlite::Connection c = sqlite::Connection::open(file, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE);
  c.busy_timeout(2000);
  if (c.read_only()) throw StoreError(where + "the file is read-only");
  c.exec("PRAGMA journal_mode = WAL");
  c.exec("PRAGMA synchronous = NORMAL");  // WAL: a commit survives a process crash
  c.exec("PRAGMA foreign_keys = ON");
  if (max_page_count > 0) c.exec("PRAGMA max_page_count = " + std::to_string(max_page_count));
  migrate(c, where);
  // A real write now, so that a read-only file or a full disk shows at start.
  put_meta(c, "opened_at", utc_now(), /*replace=*/true);
  auto inserts = prepare_inserts(c, std::make_index_sequence<std::variant_size_v<rows::Row>>{});
  sqlite::Statement run_start = c.prepare(rows::RunStart::sql, /*persistent=*/true);
  const std::optional<FileId> main = identity(file);
  if (!main) throw StoreError(where + "the database file vanished while it was opened");
  return std::unique_ptr<Db>(new Db{std::move(c), std::move(inserts), std::move(run_start), *main,
                                    identity(sibling(file, "-wal")),
                                    identity(sibling(file, "-shm"))});
}

Store::Store(const fs::path& file, std::size_t max_pending_rows, std::int64_t max_page_count)
    : path_(file),
      max_pending_(max_pending_rows),
      db_(open_db(file, max_page_count)),
      max_page_count_(max_page_count) {
  writer_ = std::thread([this] { writer_loop(); });
}

Store::~Store() { close(); }

StoreStats Store::close() {
  if (writer_.joinable()) {
    flush();
    {
      std::lock_guard lock(mutex_);
      stopping_ = true;
    }
    wake_.notify_all();
    writer_.join();
    std::lock_guard db_lock(db_mutex_);
    if (db_ && !file_is_ours()) {  // gone or replaced since the last round: counted, not recreated
      give_up_file();
      std::lock_guard lock(mutex_);
      stats_.last_error = path_.string() + ": " + orphan_note_;
    }
    db_.reset();  // the last connection checkpoints the WAL into the file
  }
  return stats();
}

std::int64_t Store::begin_run(const RunInfo& info) {
  std::lock_guard db_lock(db_mutex_);  // the writer uses the connection too
  std::string error;
  if (!ensure_file(error)) throw StoreError(error + " (cannot record the run)");
  rows::RunStart row{std::nullopt, info.scenario, info.aggregator, info.params_json,
                     info.seed,    info.mode,     utc_now()};
  sqlite::Statement& s = db_->run_start;
  try {
    row.bind(s);
    s.step();
    s.reset();
  } catch (const StoreError& e) {
    s.reset();
    throw StoreError(std::string("cannot record the run: ") + e.what(), e.code);
  }
  row.id = db_->conn.last_insert_rowid();
  runs_.push_back(std::move(row));
  return *runs_.back().id;
}

std::string Store::secret(const std::string& key) {
  std::lock_guard db_lock(db_mutex_);  // the writer uses the connection too
  std::string error;
  if (!ensure_file(error)) throw StoreError(error + " (cannot keep the secret '" + key + "')");
  try {
    std::optional<std::string> value = meta_value(db_->conn, key);
    if (!value) {
      // OR IGNORE, then read back: another process on the file may have made one first.
      put_meta(db_->conn, key, random_hex(32), /*replace=*/false);
      value = meta_value(db_->conn, key);
      if (!value) throw StoreError(path_.string() + ": the secret was not kept");
    }
    secrets_[key] = *value;
    return *value;
  } catch (const StoreError& e) {
    throw StoreError("cannot keep the secret '" + key + "': " + e.what(), e.code);
  }
}

void Store::write_now(const rows::Row& row) {
  std::lock_guard db_lock(db_mutex_);  // the writer uses the connection too
  const std::string what = "cannot write to " + table_of(row) + " now";
  {
    std::lock_guard lock(mutex_);
    if (stopping_) throw StoreError(path_.string() + ": the store is closed (" + what + ")");
  }
  std::string error;
  if (!ensure_file(error)) throw StoreError(error + " (" + what + ")");
  sqlite::Connection& c = db_->conn;
  // The writer never leaves a transaction open when it lets go of the
  // connection; if a failed ROLLBACK ever did, this row would not be committed.
  if (sqlite3_get_autocommit(c.get()) == 0) c.exec_noexcept("ROLLBACK");
  if (sqlite3_get_autocommit(c.get()) == 0)
    throw StoreError(path_.string() + ": a transaction is stuck open (" + what + ")");
  sqlite::Statement& s = db_->insert[row.index()];
  try {
    std::visit([&](const auto& r) { r.bind(s); }, row);
    s.step();  // autocommit: committed when it returns
    s.reset();
  } catch (const StoreError& e) {
    s.reset();
    std::lock_guard lock(mutex_);
    stats_.last_error = what + ": " + e.what();
    throw StoreError(stats_.last_error, e.code);
  }
  std::lock_guard lock(mutex_);
  ++stats_.rows_queued;
  ++stats_.rows_written;
}

void Store::append(rows::Row row) {
  bool wake = false;
  {
    std::lock_guard lock(mutex_);
    ++stats_.rows_queued;
    if (stopping_ || queue_.size() + in_flight_ >= max_pending_) {
      // Over the limit (or closed): counted, never blocking the caller. The
      // reason is written once per run of such drops, not for every row.
      ++stats_.rows_dropped;
      ++stats_.rows_over_limit;
      if (const Drop cause = stopping_ ? Drop::closed : Drop::over_limit; last_drop_ != cause) {
        std::string reason = "queued after the store was closed";
        if (cause == Drop::over_limit) {
          reason = "more than " + std::to_string(max_pending_) + " rows pending";
          if (!stats_.error_now.empty()) reason += ": " + stats_.error_now;
        }
        note_drop(cause, std::move(reason));
      }
      return;
    }
    queue_.push_back(std::move(row));
    ++queued_seq_;
    wake = queue_.size() % chunk_rows == 0;  // a backlog: commit before the 50 ms tick
  }
  if (wake) wake_.notify_one();
}

void Store::end_run(std::int64_t run, double duration_s, rows::RunOutcome outcome) {
  append(rows::RunEnd{run, duration_s, outcome, utc_now()});
}
void Store::worker(std::int64_t run, std::int64_t worker, const std::string& name,
                   const std::string& kind, double joined_t) {
  append(rows::WorkerJoined{run, worker, name, kind, joined_t});
}
void Store::worker_left(std::int64_t run, std::int64_t worker, double left_t) {
  append(rows::WorkerLeft{run, worker, left_t});
}
void Store::vote(std::int64_t run, double t, std::int64_t worker, agg::Action action, bool accepted,
                 const std::string& reason) {
  append(rows::Vote{run, t, worker, action, accepted, reason});
}
void Store::decision(std::int64_t run, double t, agg::Decision d) {
  append(rows::Decision{run, t, d});
}
void Store::weight(std::int64_t run, double t, std::int64_t worker, double weight, bool leader) {
  append(rows::Weight{run, t, worker, weight, leader});
}
void Store::sample(std::int64_t run, const sim::Sample& s) {
  append(rows::TrajectorySample{run, s});
}
void Store::event(std::int64_t run, const sim::Event& e) {
  append(rows::Event{run, e.t_s, std::string(sim::to_string(e.kind)), e.index, e.data});
}

bool Store::flush() {
  std::unique_lock lock(mutex_);
  const std::uint64_t target = queued_seq_;
  const std::uint64_t failed_before = stats_.failed_commits;
  wake_.notify_one();
  // Wait for the rows queued so far; give up after a few failed retries.
  flushed_.wait(lock, [&] {
    return settled_seq_ >= target || stats_.failed_commits >= failed_before + 5 || writer_exited_;
  });
  return settled_seq_ >= target && stats_.rows_dropped == 0;
}

StoreStats Store::stats() const {
  std::lock_guard lock(mutex_);
  assert(counts_hold());
  StoreStats s = stats_;
  s.pending = queue_.size() + in_flight_;
  return s;
}

bool Store::counts_hold() const {
  const std::uint64_t pending = queue_.size() + in_flight_;
  return stats_.rows_queued == stats_.rows_written + stats_.rows_dropped + pending &&  // 1
         stats_.rows_lost <= stats_.rows_dropped &&                                    // 2
         stats_.degraded == !stats_.error_now.empty() &&                               // 3
         stats_.rows_dropped == stats_.rows_refused + stats_.rows_over_limit +         // 4
                                    stats_.rows_given_up + stats_.rows_lost &&
         queued_seq_ - settled_seq_ == pending;
}

// The caller holds mutex_ and has counted the rows.
void Store::note_drop(Drop cause, std::string reason) {
  last_drop_ = cause;
  stats_.drop_reason = std::move(reason);
}

std::string describe_drops(const StoreStats& stats) {
  std::string text;
  const std::pair<std::uint64_t, const char*> causes[] = {
      {stats.rows_given_up, "given up at close"},
      {stats.rows_over_limit, "over the pending limit or after close"},
      {stats.rows_refused, "refused by the schema"},
      {stats.rows_lost, "lost with the file"}};
  for (const auto& [n, cause] : causes)
    if (n > 0) text += (text.empty() ? "" : ", ") + std::to_string(n) + " " + cause;
  if (!text.empty() && !stats.drop_reason.empty()) text += "; last reason: " + stats.drop_reason;
  return text;
}

void Store::set_max_page_count(std::int64_t pages) {
  std::lock_guard db_lock(db_mutex_);
  max_page_count_ = pages;
  // SQLite's largest page count: "no limit".
  if (db_)
    db_->conn.exec("PRAGMA max_page_count = " + std::to_string(pages > 0 ? pages : 4294967294));
}

Store::Chunk Store::commit(const rows::Row* first, std::size_t count) {
  sqlite::Connection& c = db_->conn;
  Chunk out;
  try {
    c.exec("BEGIN IMMEDIATE");
  } catch (const StoreError& e) {
    out.error = failure_text(e, c);
    return out;
  }
  for (std::size_t i = 0; i < count; ++i) {
    const rows::Row& row = first[i];
    sqlite::Statement& s = db_->insert[row.index()];
    try {
      std::visit([&](const auto& r) { r.bind(s); }, row);
      s.step();
      s.reset();
    } catch (const StoreError& e) {
      s.reset();
      if (sqlite::is_constraint(e.code)) {  // this row can never be written; the others can
        ++out.refused;
        out.error = std::string("a row was refused: ") + e.what();
        continue;
      }
      out.error = failure_text(e, c);  // before the ROLLBACK: SQLite's errno is this failure's
      c.exec_noexcept("ROLLBACK");
      out.refused = 0;
      return out;
    }
  }
  try {
    c.exec("COMMIT");
  } catch (const StoreError& e) {
    out.error = failure_text(e, c);
    c.exec_noexcept("ROLLBACK");
    out.refused = 0;
    return out;
  }
  out.ok = true;
  return out;
}

void Store::writer_loop() {
  ::pthread_setname_np(::pthread_self(), "crowddrone-log");  // in top -H and perf
  using namespace std::chrono_literals;
  std::vector<rows::Row> batch;  // taken from the queue, oldest first
  std::size_t done = 0;          // batch[0, done) is committed
  int failures_while_stopping = 0;
  std::unique_lock lock(mutex_);
  for (;;) {
    wake_.wait_for(lock, 50ms, [&] { return stopping_ || !queue_.empty(); });
    // Take the queue, after whatever failed before (which goes first).
    if (done > 0) {
      batch.erase(batch.begin(), batch.begin() + static_cast<std::ptrdiff_t>(done));
      done = 0;
    }
    if (batch.empty()) {
      batch.swap(queue_);
    } else {
      batch.insert(batch.end(), std::make_move_iterator(queue_.begin()),
                   std::make_move_iterator(queue_.end()));
      queue_.clear();
    }
    in_flight_ = batch.size();
    lock.unlock();

    // Commit outside the queue's lock: producers keep appending meanwhile.
    bool ok = false;
    std::string error;
    {
      std::lock_guard db_lock(db_mutex_);
      ok = ensure_file(error);  // every round, idle or not: a vanished file shows within 50 ms
      while (ok && done < batch.size()) {
        const std::size_t n = std::min(chunk_rows, batch.size() - done);
        Chunk chunk = commit(batch.data() + done, n);
        if (!chunk.ok) {
          ok = false;
          error = std::move(chunk.error);
          break;
        }
        done += n;
        std::lock_guard count(mutex_);
        stats_.rows_written += n - chunk.refused;
        stats_.rows_dropped += chunk.refused;
        stats_.rows_refused += chunk.refused;
        if (chunk.refused > 0) {
          note_drop(Drop::refused, chunk.error);
          stats_.last_error = std::move(chunk.error);
        }
        ++stats_.commits;
        settled_seq_ += n;
        in_flight_ = batch.size() - done;
        stats_.degraded = false;
        stats_.error_now.clear();
        flushed_.notify_all();
      }
    }

    lock.lock();
    if (done == batch.size()) {
      batch.clear();
      done = 0;
    }
    if (!ok) {
      ++stats_.failed_commits;
      stats_.degraded = true;
      stats_.error_now = error;
      stats_.last_error = error;
    }
    assert(counts_hold());
    const bool idle = batch.empty() && queue_.empty();
    if (stopping_ && (idle || (!ok && ++failures_while_stopping >= 3))) {
      // Shutting down: what is still pending now cannot be written. Counted,
      // with the failure that kept it out (only a failed round leaves rows).
      const std::size_t left = (batch.size() - done) + queue_.size();
      stats_.rows_dropped += left;
      stats_.rows_given_up += left;
      if (left > 0) {
        note_drop(Drop::given_up,
                  std::to_string(left) + " rows not written at close: " + stats_.error_now);
      }
      settled_seq_ += left;
      batch.clear();
      queue_.clear();
      in_flight_ = 0;
      writer_exited_ = true;
      flushed_.notify_all();
      return;
    }
    flushed_.notify_all();
    if (!ok) {
      lock.unlock();
      std::this_thread::sleep_for(100ms);  // then retry the same rows, oldest first
      lock.lock();
    }
  }
}

void StoreObserver::on_vote(const sim::VoteRecord& v) {
  store_.vote(run_, v.t_s, v.member, v.action, true);
}
void StoreObserver::on_decision(const sim::DecisionRecord& d) {
  store_.decision(run_, d.t_s, d.decision);
}
void StoreObserver::on_sample(const sim::Sample& s) { store_.sample(run_, s); }
void StoreObserver::on_event(const sim::Event& e) { store_.event(run_, e); }
void StoreObserver::on_weights(double t_s, const agg::Snapshot& snapshot) {
  for (const auto& m : snapshot.members)
    if (m.connected) store_.weight(run_, t_s, m.id, m.weight, snapshot.leader == m.id);
}

std::string random_hex(std::size_t bytes) {
  std::vector<unsigned char> raw(bytes);
  if (RAND_bytes(raw.data(), static_cast<int>(raw.size())) != 1)
    throw StoreError("the random generator failed (OpenSSL RAND_bytes)");
  static constexpr char digits[] = "0123456789abcdef";
  std::string hex;
  hex.reserve(2 * bytes);
  for (const unsigned char b : raw) {
    hex += digits[b >> 4];
    hex += digits[b & 0xf];
  }
  return hex;
}

}  // namespace crowddrone::server
