#include "server/store/store.hpp"

#include <sqlite3.h>

#include <chrono>
#include <ctime>
#include <variant>

namespace crowddrone::server {

namespace {

// Schema migrations, applied in order; migration i takes user_version i to i + 1.
const char* const migrations[] = {
    R"sql(
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE runs (
  id          INTEGER PRIMARY KEY,
  scenario    TEXT NOT NULL,
  aggregator  TEXT NOT NULL,
  params      TEXT NOT NULL,          -- JSON: window, alpha, w0, hold, speeds, dt, crowd
  seed        INTEGER NOT NULL,
  mode        TEXT NOT NULL CHECK (mode IN ('live', 'simulated')),
  started_at  TEXT NOT NULL,          -- UTC, ISO 8601
  ended_at    TEXT,
  duration_s  REAL,
  outcome     TEXT                    -- completed, goal, stopped, ...
);
CREATE TABLE workers (
  run       INTEGER NOT NULL REFERENCES runs(id),
  worker    INTEGER NOT NULL,         -- the member id the aggregator knows
  name      TEXT NOT NULL,            -- MTurk workerId, or bot-N
  kind      TEXT NOT NULL,            -- human or the bot's kind
  joined_t  REAL NOT NULL,
  left_t    REAL,
  PRIMARY KEY (run, worker)
);
CREATE TABLE votes (
  run       INTEGER NOT NULL REFERENCES runs(id),
  t         REAL NOT NULL,            -- run time, seconds
  worker    INTEGER NOT NULL,
  action    TEXT NOT NULL,            -- forward, backward, left, right
  accepted  INTEGER NOT NULL,         -- 0 when rejected
  reason    TEXT                      -- why it was rejected (rate_limited, ...)
);
CREATE TABLE decisions (
  run INTEGER NOT NULL REFERENCES runs(id), t REAL NOT NULL,
  linear INTEGER NOT NULL, angular INTEGER NOT NULL
);
CREATE TABLE weights (
  run INTEGER NOT NULL REFERENCES runs(id), t REAL NOT NULL,
  worker INTEGER NOT NULL, weight REAL NOT NULL, leader INTEGER NOT NULL
);
CREATE TABLE trajectory (
  run INTEGER NOT NULL REFERENCES runs(id), t REAL NOT NULL,
  x REAL NOT NULL, y REAL NOT NULL, z REAL NOT NULL, yaw REAL NOT NULL,
  vx REAL NOT NULL, vy REAL NOT NULL, vz REAL NOT NULL, yaw_rate REAL NOT NULL,
  linear INTEGER NOT NULL, angular INTEGER NOT NULL, executing INTEGER NOT NULL
);
CREATE TABLE events (
  run INTEGER NOT NULL REFERENCES runs(id), t REAL NOT NULL,
  kind TEXT NOT NULL,                 -- ring_passed, wall_spawned, goal_reached, collision, ...
  idx INTEGER NOT NULL,               -- ring id, trigger number, member id
  data TEXT NOT NULL                  -- JSON
);
CREATE INDEX votes_run_t ON votes (run, t);
CREATE INDEX decisions_run_t ON decisions (run, t);
CREATE INDEX weights_run_t ON weights (run, t);
CREATE INDEX trajectory_run_t ON trajectory (run, t);
CREATE INDEX events_run_t ON events (run, t);
)sql",
};

std::string utc_now() {
  const std::time_t now = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&now, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

struct StmtDelete {
  void operator()(sqlite3_stmt* s) const { sqlite3_finalize(s); }
};
using Stmt = std::unique_ptr<sqlite3_stmt, StmtDelete>;

}  // namespace

std::string run_params_json(const agg::Params& p, const sim::ArenaConfig& a,
                            const std::string& crowd, const std::string& extra) {
  char buf[512];
  std::snprintf(buf, sizeof buf,
                "{\"window_s\":%.17g,\"alpha\":%.17g,\"w0\":%.17g,\"hold_s\":%.17g,"
                "\"max_speed_mps\":%.17g,\"max_yaw_rate_rps\":%.17g,\"dt_s\":%.17g,"
                "\"sample_hz\":%.17g,\"crowd\":\"",
                p.window_s, p.alpha, p.w0, a.hold_s, a.max_speed_mps, a.max_yaw_rate_rps, a.dt_s,
                a.sample_hz);
  std::string out = buf;
  for (char c : crowd)
    if (c != '"' && c != '\\') out += c;  // crowd specs are plain words, digits, ':' and ','
  out += "\"";
  if (!extra.empty()) out += "," + extra;
  return out + "}";
}

struct Store::Row {
  enum class Kind { worker, worker_left, vote, decision, weight, sample, event, end_run } kind;
  Row(Kind k, std::int64_t r, double time, std::int64_t a = 0, std::int64_t b = 0,
      std::int64_t c = 0)
      : kind(k), run(r), t(time), i0(a), i1(b), i2(c) {}
  std::int64_t run = 0;
  double t = 0;
  std::int64_t i0 = 0, i1 = 0, i2 = 0;
  double d[9] = {};
  std::string s0, s1;
};

struct Store::Db {
  struct Close {
    void operator()(sqlite3* handle) const { sqlite3_close_v2(handle); }
  };
  std::unique_ptr<sqlite3, Close> db;
  Stmt worker, worker_left, vote, decision, weight, sample, event, end_run;

  void exec(const char* sql) {
    char* err = nullptr;
    if (sqlite3_exec(db.get(), sql, nullptr, nullptr, &err) != SQLITE_OK) {
      std::string msg = err != nullptr ? err : sqlite3_errmsg(db.get());
      sqlite3_free(err);
      throw StoreError(msg);
    }
  }
  Stmt prepare(const char* sql) {
    sqlite3_stmt* s = nullptr;
    if (sqlite3_prepare_v3(db.get(), sql, -1, SQLITE_PREPARE_PERSISTENT, &s, nullptr) != SQLITE_OK)
      throw StoreError(sqlite3_errmsg(db.get()));
    return Stmt(s);
  }
};

Store::Store(const std::filesystem::path& file, std::size_t max_pending_rows,
             std::int64_t max_page_count)
    : path_(file), max_pending_(max_pending_rows), db_(std::make_unique<Db>()) {
  const std::string where = file.string() + ": ";
  sqlite3* raw = nullptr;
  const int rc =
      sqlite3_open_v2(file.c_str(), &raw, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, nullptr);
  db_->db.reset(raw);
  if (rc != SQLITE_OK)
    throw StoreError(where + "cannot open the database: " +
                     (raw != nullptr ? sqlite3_errmsg(raw) : sqlite3_errstr(rc)));
  sqlite3_busy_timeout(raw, 2000);
  try {
    if (sqlite3_db_readonly(raw, "main") == 1) throw StoreError("the file is read-only");
    db_->exec("PRAGMA journal_mode = WAL");
    db_->exec("PRAGMA synchronous = NORMAL");  // WAL: a commit survives a process crash
    db_->exec("PRAGMA foreign_keys = ON");
    if (max_page_count > 0)
      db_->exec(("PRAGMA max_page_count = " + std::to_string(max_page_count)).c_str());
    // Migrate by user_version.
    Stmt v = db_->prepare("PRAGMA user_version");
    int version = sqlite3_step(v.get()) == SQLITE_ROW ? sqlite3_column_int(v.get(), 0) : 0;
    v.reset();
    if (version > schema_version)
      throw StoreError("schema version " + std::to_string(version) +
                       " is newer than this program's " + std::to_string(schema_version));
    for (; version < schema_version; ++version) {
      db_->exec("BEGIN IMMEDIATE");
      db_->exec(migrations[version]);
      db_->exec(("PRAGMA user_version = " + std::to_string(version + 1)).c_str());
      db_->exec("COMMIT");
    }
    // A real write now, so that a read-only file or a full disk shows at start.
    db_->exec(("INSERT OR REPLACE INTO meta (key, value) VALUES ('opened_at', '" + utc_now() + "')")
                  .c_str());
  } catch (const StoreError& e) {
    throw StoreError(where + e.what());
  }
  db_->worker = db_->prepare(
      "INSERT OR REPLACE INTO workers (run, worker, name, kind, joined_t) VALUES (?,?,?,?,?)");
  db_->worker_left = db_->prepare("UPDATE workers SET left_t = ? WHERE run = ? AND worker = ?");
  db_->vote = db_->prepare(
      "INSERT INTO votes (run, t, worker, action, accepted, reason) VALUES (?,?,?,?,?,?)");
  db_->decision = db_->prepare("INSERT INTO decisions (run, t, linear, angular) VALUES (?,?,?,?)");
  db_->weight =
      db_->prepare("INSERT INTO weights (run, t, worker, weight, leader) VALUES (?,?,?,?,?)");
  db_->sample = db_->prepare(
      "INSERT INTO trajectory (run, t, x, y, z, yaw, vx, vy, vz, yaw_rate, linear, angular, "
      "executing) VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?)");
  db_->event = db_->prepare("INSERT INTO events (run, t, kind, idx, data) VALUES (?,?,?,?,?)");
  db_->end_run =
      db_->prepare("UPDATE runs SET ended_at = ?, duration_s = ?, outcome = ? WHERE id = ?");
  writer_ = std::thread([this] { writer_loop(); });
}

Store::~Store() {
  flush();
  {
    std::lock_guard lock(mutex_);
    stopping_ = true;
  }
  wake_.notify_all();
  writer_.join();
}

std::int64_t Store::begin_run(const RunInfo& info) {
  std::lock_guard lock(db_mutex_);  // the writer uses the connection too
  Stmt s = db_->prepare(
      "INSERT INTO runs (scenario, aggregator, params, seed, mode, started_at) "
      "VALUES (?,?,?,?,?,?)");
  const std::string now = utc_now();
  sqlite3_bind_text(s.get(), 1, info.scenario.c_str(), -1, SQLITE_TRANSIENT);
  sqlite3_bind_text(s.get(), 2, info.aggregator.c_str(), -1, SQLITE_TRANSIENT);
  sqlite3_bind_text(s.get(), 3, info.params_json.c_str(), -1, SQLITE_TRANSIENT);
  sqlite3_bind_int64(s.get(), 4, info.seed);
  sqlite3_bind_text(s.get(), 5, info.mode.c_str(), -1, SQLITE_TRANSIENT);
  sqlite3_bind_text(s.get(), 6, now.c_str(), -1, SQLITE_TRANSIENT);
  if (sqlite3_step(s.get()) != SQLITE_DONE)
    throw StoreError(path_.string() + ": cannot record the run: " + sqlite3_errmsg(db_->db.get()));
  return sqlite3_last_insert_rowid(db_->db.get());
}

void Store::push(Row row) {
  bool wake = false;
  {
    std::lock_guard lock(mutex_);
    if (queue_.size() >= max_pending_) {
      ++stats_.rows_dropped;  // over the limit: counted, never blocking the caller
      ++queued_seq_;
      ++committed_seq_;
      return;
    }
    queue_.push_back(std::move(row));
    ++queued_seq_;
    wake = queue_.size() % 8192 == 0;  // a big backlog: commit before the 50 ms tick
  }
  if (wake) wake_.notify_one();
}

void Store::end_run(std::int64_t run, double duration_s, const std::string& outcome) {
  Row r{Row::Kind::end_run, run, duration_s};
  r.s0 = outcome;
  r.s1 = utc_now();
  push(std::move(r));
}
void Store::worker(std::int64_t run, std::int64_t worker, const std::string& name,
                   const std::string& kind, double joined_t) {
  Row r{Row::Kind::worker, run, joined_t, worker};
  r.s0 = name;
  r.s1 = kind;
  push(std::move(r));
}
void Store::worker_left(std::int64_t run, std::int64_t worker, double left_t) {
  push(Row(Row::Kind::worker_left, run, left_t, worker));
}
void Store::vote(std::int64_t run, double t, std::int64_t worker, agg::Action action, bool accepted,
                 const std::string& reason) {
  Row r{Row::Kind::vote, run, t, worker, static_cast<std::int64_t>(action), accepted ? 1 : 0};
  r.s0 = reason;
  push(std::move(r));
}
void Store::decision(std::int64_t run, double t, agg::Decision d) {
  push(Row(Row::Kind::decision, run, t, d.linear, d.angular));
}
void Store::weight(std::int64_t run, double t, std::int64_t worker, double weight, bool leader) {
  Row r{Row::Kind::weight, run, t, worker, leader ? 1 : 0};
  r.d[0] = weight;
  push(std::move(r));
}
void Store::sample(std::int64_t run, const sim::Sample& s) {
  Row r{Row::Kind::sample, run, s.t_s, s.executed.linear, s.executed.angular, s.executing ? 1 : 0};
  const double d[9] = {s.position_m.x,   s.position_m.y,   s.position_m.z,
                       s.yaw_rad,        s.velocity_mps.x, s.velocity_mps.y,
                       s.velocity_mps.z, s.yaw_rate_rps,   0};
  std::copy(std::begin(d), std::end(d), r.d);
  push(std::move(r));
}
void Store::event(std::int64_t run, const sim::Event& e) {
  Row r{Row::Kind::event, run, e.t_s, e.index};
  r.s0 = std::string(sim::to_string(e.kind));
  r.s1 = e.data;
  push(std::move(r));
}

bool Store::flush() {
  std::unique_lock lock(mutex_);
  const std::uint64_t target = queued_seq_;
  const std::uint64_t failed_before = stats_.failed_commits;
  wake_.notify_one();
  // Wait for the rows queued so far; give up after a few failed retries.
  flushed_.wait(
      lock, [&] { return committed_seq_ >= target || stats_.failed_commits >= failed_before + 5; });
  return committed_seq_ >= target;
}

StoreStats Store::stats() const {
  std::lock_guard lock(mutex_);
  StoreStats s = stats_;
  s.pending = queue_.size() + in_flight_;
  return s;
}

void Store::writer_loop() {
  using namespace std::chrono_literals;
  std::vector<Row> batch;
  int retries_while_stopping = 0;
  std::unique_lock lock(mutex_);
  for (;;) {
    wake_.wait_for(lock, 50ms, [&] { return stopping_ || !queue_.empty(); });
    if (queue_.empty() && batch.empty()) {
      if (stopping_) return;
      continue;
    }
    // Take the queue (after any batch that failed before, which goes first).
    if (batch.empty())
      batch.swap(queue_);
    else {
      batch.insert(batch.end(), std::make_move_iterator(queue_.begin()),
                   std::make_move_iterator(queue_.end()));
      queue_.clear();
    }
    const std::size_t n = batch.size();
    in_flight_ = n;
    bool ok;
    std::string error;
    {
      // Commit outside the queue's lock: producers keep appending meanwhile.
      lock.unlock();
      std::lock_guard db_lock(db_mutex_);
      ok = commit(batch);
      if (!ok) error = commit_error_;
      lock.lock();
    }
    if (ok) {
      stats_.rows_written += n;
      ++stats_.commits;
      committed_seq_ += n;
      batch.clear();
      in_flight_ = 0;
    } else {
      ++stats_.failed_commits;
      stats_.last_error = error;
      if (batch.size() > max_pending_) {  // cannot keep it all: drop the oldest
        const std::size_t drop = batch.size() - max_pending_;
        batch.erase(batch.begin(), batch.begin() + static_cast<std::ptrdiff_t>(drop));
        stats_.rows_dropped += drop;
        committed_seq_ += drop;
      }
      if (stopping_ && ++retries_while_stopping >= 3) {  // shutting down: give up, counted
        stats_.rows_dropped += batch.size() + queue_.size();
        committed_seq_ += batch.size() + queue_.size();
        batch.clear();
        queue_.clear();
        in_flight_ = 0;
        flushed_.notify_all();
        return;
      }
      in_flight_ = batch.size();
      flushed_.notify_all();
      lock.unlock();
      std::this_thread::sleep_for(100ms);  // then retry the same rows
      lock.lock();
      continue;
    }
    flushed_.notify_all();
    if (stopping_ && queue_.empty()) return;
  }
}

bool Store::commit(std::vector<Row>& batch) {
  sqlite3* db = db_->db.get();
  if (sqlite3_exec(db, "BEGIN IMMEDIATE", nullptr, nullptr, nullptr) != SQLITE_OK) {
    commit_error_ = sqlite3_errmsg(db);
    return false;
  }
  auto run = [&](sqlite3_stmt* s) {
    const int rc = sqlite3_step(s);
    sqlite3_reset(s);
    return rc == SQLITE_DONE;
  };
  bool ok = true;
  for (const Row& r : batch) {
    sqlite3_stmt* s = nullptr;
    switch (r.kind) {
      case Row::Kind::worker:
        s = db_->worker.get();
        sqlite3_bind_int64(s, 1, r.run);
        sqlite3_bind_int64(s, 2, r.i0);
        sqlite3_bind_text(s, 3, r.s0.c_str(), -1, SQLITE_STATIC);
        sqlite3_bind_text(s, 4, r.s1.c_str(), -1, SQLITE_STATIC);
        sqlite3_bind_double(s, 5, r.t);
        break;
      case Row::Kind::worker_left:
        s = db_->worker_left.get();
        sqlite3_bind_double(s, 1, r.t);
        sqlite3_bind_int64(s, 2, r.run);
        sqlite3_bind_int64(s, 3, r.i0);
        break;
      case Row::Kind::vote:
        s = db_->vote.get();
        sqlite3_bind_int64(s, 1, r.run);
        sqlite3_bind_double(s, 2, r.t);
        sqlite3_bind_int64(s, 3, r.i0);
        sqlite3_bind_text(s, 4, agg::to_string(static_cast<agg::Action>(r.i1)).data(), -1,
                          SQLITE_STATIC);
        sqlite3_bind_int64(s, 5, r.i2);
        if (r.s0.empty())
          sqlite3_bind_null(s, 6);
        else
          sqlite3_bind_text(s, 6, r.s0.c_str(), -1, SQLITE_STATIC);
        break;
      case Row::Kind::decision:
        s = db_->decision.get();
        sqlite3_bind_int64(s, 1, r.run);
        sqlite3_bind_double(s, 2, r.t);
        sqlite3_bind_int64(s, 3, r.i0);
        sqlite3_bind_int64(s, 4, r.i1);
        break;
      case Row::Kind::weight:
        s = db_->weight.get();
        sqlite3_bind_int64(s, 1, r.run);
        sqlite3_bind_double(s, 2, r.t);
        sqlite3_bind_int64(s, 3, r.i0);
        sqlite3_bind_double(s, 4, r.d[0]);
        sqlite3_bind_int64(s, 5, r.i1);
        break;
      case Row::Kind::sample:
        s = db_->sample.get();
        sqlite3_bind_int64(s, 1, r.run);
        sqlite3_bind_double(s, 2, r.t);
        for (int k = 0; k < 8; ++k) sqlite3_bind_double(s, 3 + k, r.d[k]);
        sqlite3_bind_int64(s, 11, r.i0);
        sqlite3_bind_int64(s, 12, r.i1);
        sqlite3_bind_int64(s, 13, r.i2);
        break;
      case Row::Kind::event:
        s = db_->event.get();
        sqlite3_bind_int64(s, 1, r.run);
        sqlite3_bind_double(s, 2, r.t);
        sqlite3_bind_text(s, 3, r.s0.c_str(), -1, SQLITE_STATIC);
        sqlite3_bind_int64(s, 4, r.i0);
        sqlite3_bind_text(s, 5, r.s1.c_str(), -1, SQLITE_STATIC);
        break;
      case Row::Kind::end_run:
        s = db_->end_run.get();
        sqlite3_bind_text(s, 1, r.s1.c_str(), -1, SQLITE_STATIC);
        sqlite3_bind_double(s, 2, r.t);
        sqlite3_bind_text(s, 3, r.s0.c_str(), -1, SQLITE_STATIC);
        sqlite3_bind_int64(s, 4, r.run);
        break;
    }
    if (!run(s)) {
      ok = false;
      break;
    }
  }
  if (ok && sqlite3_exec(db, "COMMIT", nullptr, nullptr, nullptr) == SQLITE_OK) return true;
  commit_error_ = sqlite3_errmsg(db);
  sqlite3_exec(db, "ROLLBACK", nullptr, nullptr, nullptr);
  return false;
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

}  // namespace crowddrone::server
