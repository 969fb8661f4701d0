// The run log's writer (store.hpp): schema and migrations, the writer thread
// and its chunked commits, and what happens when the file goes away.
#include "server/store/store.hpp"

#include <pthread.h>

#include <openssl/rand.h>
#include <sqlite3.h>
#include <sys/stat.h>

#include <array>
#include <cassert>
#include <cerrno>
#include <chrono>
#include <ctime>
#include <iterator>
#include <optional>
#include <string_view>
#include <system_error>
#include <type_traits>
#include <utility>
#include <variant>

#include "server/store/run_params.hpp"

namespace crowddrone::server {

namespace fs = std::filesystem;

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
    // 1 -> 2: the study (issue 10). Times are unix seconds (UTC, fractional).
    R"sql(
CREATE TABLE assignments (
  assignment           TEXT PRIMARY KEY,   -- MTurk assignmentId
  worker               TEXT NOT NULL,      -- MTurk workerId
  hit                  TEXT NOT NULL,      -- MTurk hitId
  submit_to            TEXT NOT NULL,      -- turkSubmitTo as given (may be '')
  first_seen_at        REAL NOT NULL,
  last_seen_at         REAL NOT NULL,      -- the last heartbeat
  phase                TEXT NOT NULL,      -- the current phase (kept by phases_keep_assignment)
  exit_status          TEXT,               -- completed, lobby_timeout, ... (by the trigger)
  ended_at             REAL,               -- when the exit status was set (by the trigger)
  code                 TEXT NOT NULL,      -- the completion code
  base_usd             REAL NOT NULL,      -- the study's pay rules when first seen
  waiting_usd_per_min  REAL NOT NULL,
  min_votes_per_min    REAL NOT NULL
);
CREATE TABLE phases (
  id           INTEGER PRIMARY KEY,
  assignment   TEXT NOT NULL,
  at           REAL NOT NULL,
  phase        TEXT NOT NULL,              -- preview, lobby, called, flying, done, away, ...
  reason       TEXT NOT NULL,              -- accepted, call, confirmed, missed_call, ...
  exit_status  TEXT                        -- set when the phase ends the assignment
);
CREATE TRIGGER phases_keep_assignment AFTER INSERT ON phases
BEGIN
  UPDATE assignments SET phase = NEW.phase WHERE assignment = NEW.assignment;
  UPDATE assignments SET exit_status = NEW.exit_status, ended_at = NEW.at
    WHERE assignment = NEW.assignment AND NEW.exit_status IS NOT NULL;
END;
CREATE TABLE assignment_runs (
  assignment  TEXT NOT NULL,
  run         INTEGER NOT NULL,            -- runs.id
  member      INTEGER NOT NULL,            -- votes.worker in that run
  PRIMARY KEY (assignment, run)
);
CREATE TABLE bans (worker TEXT PRIMARY KEY, at REAL NOT NULL, reason TEXT NOT NULL);
CREATE INDEX assignments_worker ON assignments (worker);
CREATE INDEX phases_assignment_at ON phases (assignment, at, id);
CREATE INDEX votes_run_worker ON votes (run, worker);

-- What each assignment is owed, from the log alone. A phases row's span runs
-- to the assignment's next phases row (ORDER BY at, id), the last one's to
-- its last heartbeat; never negative. Waiting is time in lobby or called.
CREATE VIEW pay AS
WITH spans AS (
  SELECT p.assignment, p.phase,
         MAX(0.0, COALESCE(LEAD(p.at) OVER (PARTITION BY p.assignment ORDER BY p.at, p.id),
                           a.last_seen_at) - p.at) AS span_s
  FROM phases AS p JOIN assignments AS a ON a.assignment = p.assignment
),
times AS (
  SELECT assignment,
         TOTAL(CASE WHEN phase IN ('lobby', 'called') THEN span_s END) AS waiting_s,
         TOTAL(CASE WHEN phase = 'flying' THEN span_s END) AS flying_s
  FROM spans GROUP BY assignment
),
voted AS (
  SELECT ar.assignment, COUNT(*) AS votes
  FROM assignment_runs AS ar
  JOIN votes AS v ON v.run = ar.run AND v.worker = ar.member AND v.accepted = 1
  GROUP BY ar.assignment
),
rated AS (
  SELECT a.assignment, a.worker, a.hit, a.phase, a.exit_status, a.code,
         a.base_usd AS base_rule_usd, a.waiting_usd_per_min, a.min_votes_per_min,
         IFNULL(t.waiting_s, 0.0) AS waiting_s, IFNULL(t.flying_s, 0.0) AS flying_s,
         IFNULL(v.votes, 0) AS votes,
         CASE WHEN IFNULL(t.flying_s, 0.0) > 0 THEN IFNULL(v.votes, 0) * 60.0 / t.flying_s
              ELSE 0.0 END AS votes_per_min
  FROM assignments AS a
  LEFT JOIN times AS t ON t.assignment = a.assignment
  LEFT JOIN voted AS v ON v.assignment = a.assignment
),
judged AS (
  SELECT *,
         CASE WHEN (exit_status = 'completed' AND votes_per_min >= min_votes_per_min)
                   OR exit_status IN ('lobby_timeout', 'released') THEN 1 ELSE 0 END
           AS participated,
         ROUND(waiting_s / 60.0 * waiting_usd_per_min, 2) AS waiting_usd
  FROM rated
)
SELECT assignment, worker, hit, phase, exit_status, code, waiting_s, flying_s, votes,
       votes_per_min, participated,
       CASE WHEN participated = 1 THEN base_rule_usd ELSE 0.0 END AS base_usd, waiting_usd,
       CASE WHEN participated = 1 THEN base_rule_usd ELSE 0.0 END + waiting_usd AS total_usd
FROM judged;
)sql",
    // 2 -> 3: the MTurk log (issue 11). Times are unix seconds (UTC, fractional).
    R"sql(
CREATE TABLE hits (
  hit          TEXT PRIMARY KEY,      -- MTurk HITId
  hit_type     TEXT NOT NULL,
  endpoint     TEXT NOT NULL,         -- the API endpoint it was created on (sandbox, live, a test double)
  url          TEXT NOT NULL,         -- the ExternalQuestion's URL
  title        TEXT NOT NULL,
  reward_usd   REAL NOT NULL,
  assignments  INTEGER NOT NULL,      -- MaxAssignments
  created_at   REAL NOT NULL,
  expires_at   REAL NOT NULL,         -- as created; expired_at says when we expired it
  source       TEXT NOT NULL,         -- 'hits create' or 'recruit'
  expired_at   REAL                   -- set by HitExpired
);
CREATE TABLE mturk_calls (
  id          INTEGER PRIMARY KEY,
  at          REAL NOT NULL,          -- when the call started
  endpoint    TEXT NOT NULL,
  operation   TEXT NOT NULL,          -- CreateHIT, SendBonus, ...
  request     TEXT NOT NULL,          -- the JSON body sent (never a secret: credentials are only in headers)
  status      INTEGER NOT NULL,       -- HTTP status of the last attempt; 0 when no answer came
  error       TEXT,                   -- the API's __type (RequestError, ThrottlingException, ...) or a network error; NULL on success
  message     TEXT,                   -- the API's Message; NULL on success
  response    TEXT,                   -- the JSON body received on success
  attempts    INTEGER NOT NULL,       -- 1 + retries
  duration_s  REAL NOT NULL
);
CREATE TABLE payments (
  token         TEXT PRIMARY KEY,     -- idempotency key; SendBonus's UniqueRequestToken
  assignment    TEXT NOT NULL,
  worker        TEXT NOT NULL,
  kind          TEXT NOT NULL,        -- approve, reject, waiting, bonus
  amount_usd    REAL NOT NULL,        -- 0 for reject
  reason        TEXT NOT NULL,        -- what the worker is told
  endpoint      TEXT NOT NULL,
  state         TEXT NOT NULL,        -- requested, done, failed
  requested_at  REAL NOT NULL,
  settled_at    REAL,                 -- when done or failed
  error         TEXT                  -- why it failed, or a note ("already paid, per MTurk")
);
CREATE INDEX mturk_calls_at ON mturk_calls (at);
CREATE INDEX payments_assignment ON payments (assignment);
)sql",
    // 3 -> 4: the admin dashboard (issue 12): every control an operator used.
    R"sql(
CREATE TABLE admin_actions (
  id      INTEGER PRIMARY KEY,
  at      REAL NOT NULL,              -- unix seconds
  action  TEXT NOT NULL,              -- call, start, next, end, aggregator, hold, kick, ban, plan
  run     INTEGER,                    -- the run being flown then (NULL: none)
  run_t   REAL,                       -- its run time then
  data    TEXT NOT NULL,              -- JSON: what was asked and what it did
  address TEXT NOT NULL               -- the dashboard's client address
);
CREATE INDEX admin_actions_at ON admin_actions (at);
)sql",
    // 4 -> 5: trust nothing the URL says (issue 25): taking part is judged by
    // attention (votes spread over the flight's 10-s windows), and what `hits
    // pay` refused to pay, and why, is kept.
    R"sql(
ALTER TABLE assignments ADD COLUMN min_active_share REAL NOT NULL DEFAULT 0.6;
CREATE TABLE pay_refusals (
  assignment    TEXT PRIMARY KEY,     -- MTurk's AssignmentId
  hit           TEXT NOT NULL,
  worker        TEXT NOT NULL,        -- the log's workerId (the page's URL); '' when not in the log
  mturk_worker  TEXT NOT NULL,        -- MTurk's WorkerId of the assignment
  reason        TEXT NOT NULL,        -- worker_mismatch, repeat, banned
  at            REAL NOT NULL         -- when hits pay (or review) found it
);
DROP VIEW pay;
-- What each assignment is owed, from the log alone. A phases row's span runs
-- to the assignment's next phases row (ORDER BY at, id), the last one's to
-- its last heartbeat; never negative. Waiting is time in lobby or called.
-- A flight's windows are 10 s of run time; an assignment's are its flying
-- time over 10 s, rounded up; it was active in those with an accepted vote.
CREATE VIEW pay AS
WITH spans AS (
  SELECT p.assignment, p.phase,
         MAX(0.0, COALESCE(LEAD(p.at) OVER (PARTITION BY p.assignment ORDER BY p.at, p.id),
                           a.last_seen_at) - p.at) AS span_s
  FROM phases AS p JOIN assignments AS a ON a.assignment = p.assignment
),
times AS (
  SELECT assignment,
         TOTAL(CASE WHEN phase IN ('lobby', 'called') THEN span_s END) AS waiting_s,
         TOTAL(CASE WHEN phase = 'flying' THEN span_s END) AS flying_s
  FROM spans GROUP BY assignment
),
voted AS (
  SELECT ar.assignment, COUNT(*) AS votes,
         COUNT(DISTINCT ar.run * 1000000 + CAST(v.t / 10.0 AS INTEGER)) AS active_windows
  FROM assignment_runs AS ar
  JOIN votes AS v ON v.run = ar.run AND v.worker = ar.member AND v.accepted = 1
  GROUP BY ar.assignment
),
rated AS (
  SELECT a.assignment, a.worker, a.hit, a.phase, a.exit_status, a.code,
         a.base_usd AS base_rule_usd, a.waiting_usd_per_min, a.min_votes_per_min,
         a.min_active_share,
         IFNULL(t.waiting_s, 0.0) AS waiting_s, IFNULL(t.flying_s, 0.0) AS flying_s,
         IFNULL(v.votes, 0) AS votes, IFNULL(v.active_windows, 0) AS active_windows,
         CASE WHEN IFNULL(t.flying_s, 0.0) > 0 THEN IFNULL(v.votes, 0) * 60.0 / t.flying_s
              ELSE 0.0 END AS votes_per_min
  FROM assignments AS a
  LEFT JOIN times AS t ON t.assignment = a.assignment
  LEFT JOIN voted AS v ON v.assignment = a.assignment
),
windowed AS (
  SELECT *,
         CAST(flying_s / 10.0 AS INTEGER) +
           (flying_s / 10.0 > CAST(flying_s / 10.0 AS INTEGER)) AS windows
  FROM rated
),
judged AS (
  SELECT *,
         CASE WHEN windows > 0 THEN MIN(1.0, active_windows * 1.0 / windows) ELSE 0.0 END
           AS active_share
  FROM windowed
),
paid AS (
  SELECT *,
         CASE WHEN exit_status = 'completed' AND votes_per_min >= min_votes_per_min
                   AND active_share >= min_active_share - 1e-9 THEN 1 ELSE 0 END
           AS participated,
         ROUND(waiting_s / 60.0 * waiting_usd_per_min, 2) AS waiting_usd
  FROM judged
)
SELECT assignment, worker, hit, phase, exit_status, code, waiting_s, flying_s, votes,
       votes_per_min, windows, active_windows, active_share, participated,
       CASE WHEN participated = 1 THEN base_rule_usd ELSE 0.0 END AS base_usd, waiting_usd,
       CASE WHEN participated = 1 THEN base_rule_usd ELSE 0.0 END + waiting_usd AS total_usd
FROM paid;
)sql",
    // 5 -> 6: the video's lag as each worker's page saw it (issue 27).
    R"sql(
CREATE TABLE video_lag (
  id          INTEGER PRIMARY KEY,
  run         INTEGER REFERENCES runs(id),  -- the run on at the window's end (NULL: none)
  worker      TEXT NOT NULL,                -- the workerId ('' for an anonymous visitor)
  assignment  TEXT NOT NULL,                -- '' outside a study
  at          REAL NOT NULL,                -- unix seconds, the 10-s window's end
  lag_p50_ms  REAL NOT NULL,                -- median age of the frames shown
  lag_p95_ms  REAL NOT NULL,                -- largest of the page's 2-s 95th percentiles
  fps         REAL NOT NULL,                -- frames shown per second
  reports     INTEGER NOT NULL              -- the page's 2-s summaries in the window
);
CREATE INDEX video_lag_by_worker ON video_lag (worker, at);
)sql",
};

// One migration per version step, no more, no fewer.
static_assert(std::size(migrations) == schema_version);

std::string utc_now() {
  const std::time_t now = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&now, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

/// Which file a path names: (st_dev, st_ino).
struct FileId {
  dev_t dev = 0;
  ino_t ino = 0;
  friend bool operator==(const FileId&, const FileId&) = default;
};

/// The file at `path`; nullopt when there is none (or it cannot be told).
std::optional<FileId> identity(const fs::path& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) return std::nullopt;
  return FileId{st.st_dev, st.st_ino};
}

/// True when `path` names no file at all (a failing stat for another reason
/// is no evidence that the file went away).
bool absent(const fs::path& path) {
  struct stat st {};
  return ::stat(path.c_str(), &st) != 0 && (errno == ENOENT || errno == ENOTDIR);
}

fs::path sibling(const fs::path& db, const char* suffix) { return db.string() + suffix; }

/// meta's value for `key`, if any.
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

std::span<const char* const> schema_migrations() { return migrations; }

/// The open file: its connection, one prepared insert per row kind (indexed
/// like rows::Row), and which files the database, its -wal and -shm were
/// when opened.
struct Store::Db {
  sqlite::Connection conn;
  std::array<sqlite::Statement, std::variant_size_v<rows::Row>> insert;
  sqlite::Statement run_start;
  FileId main;
  std::optional<FileId> wal, shm;
};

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
  // Migrate by user_version.
  int version = 0;
  {
    sqlite::Statement v = c.prepare("PRAGMA user_version");
    if (v.step()) version = v.integer(0);
  }
  if (version > schema_version)
    throw StoreError(where + "schema version " + std::to_string(version) +
                     " is newer than this program's " + std::to_string(schema_version));
  for (; version < schema_version; ++version) {
    c.exec("BEGIN IMMEDIATE");
    try {
      c.exec(migrations[version]);
      c.exec("PRAGMA user_version = " + std::to_string(version + 1));
      c.exec("COMMIT");
    } catch (const StoreError&) {
      c.exec_noexcept("ROLLBACK");
      throw;
    }
  }
  // A real write now, so that a read-only file or a full disk shows at start.
  c.exec("INSERT OR REPLACE INTO meta (key, value) VALUES ('opened_at', '" + utc_now() + "')");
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

void Store::end_run(std::int64_t run, double duration_s, const std::string& outcome) {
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

// What happens when the file at path_ is no longer the one we opened.
//
// Decision: when the path is gone (deleted, or moved away), the store
// recreates the file there: the schema and this store's run rows (same ids),
// then it goes on committing (and the secrets it handed out, in meta). The rest of a live run is
// worth keeping, and the loss is exact and visible: every row this store had committed to the old
// file is counted in rows_lost (and rows_dropped), last_error says what happened and
// files_recreated counts it. When the path names another file (replaced), the store never writes
// into it: it stays degraded, keeping its rows pending (dropped, counted, past max_pending_rows or
// at close()), until the path is gone again. It does not recreate either when a -wal or -shm that
// is not ours sits at the path (another process still using the old file): SQLite would read that
// WAL into the new file.
//
// Returns true when db_ is open on the file at path_; else false with `error`.
// The caller holds db_mutex_.
bool Store::ensure_file(std::string& error) {
  if (db_) {
    if (file_is_ours()) return true;
    give_up_file();
  }
  if (!absent(path_)) {
    error = path_.string() + ": " + orphan_note_ + "; not writing into the file now at this path";
    return false;
  }
  for (const char* suffix : {"-wal", "-shm"})
    if (!absent(sibling(path_, suffix))) {
      error = path_.string() + ": " + orphan_note_ +
              "; cannot recreate it: " + sibling(path_, suffix).string() +
              " belongs to the old file";
      return false;
    }
  try {
    auto db = open_db(path_, max_page_count_);
    for (const rows::RunStart& run : runs_) {
      run.bind(db->run_start);
      db->run_start.step();
      db->run_start.reset();
    }
    for (const auto& [key, value] : secrets_)  // tokens signed with them stay valid
      put_meta(db->conn, key, value, /*replace=*/true);
    db_ = std::move(db);
  } catch (const StoreError& e) {
    std::error_code ignored;  // a half-made file would only be mistaken for the log
    fs::remove(path_, ignored);
    fs::remove(sibling(path_, "-wal"), ignored);
    fs::remove(sibling(path_, "-shm"), ignored);
    error = path_.string() + ": " + orphan_note_ + "; cannot recreate it: " + e.what();
    return false;
  }
  std::lock_guard lock(mutex_);
  ++stats_.files_recreated;
  stats_.last_error = path_.string() + ": " + orphan_note_ + "; recreated it with " +
                      std::to_string(runs_.size()) + " run rows";
  return true;
}

// True when db_'s file is still the one at path_ (or nothing shows it is
// not); else false, with orphan_note_ saying what became of it.
bool Store::file_is_ours() {
  if (absent(path_)) {
    orphan_note_ = "the database file was deleted (or moved away)";
    return false;
  }
  const std::optional<FileId> now = identity(path_);
  if (!now || *now == db_->main) return true;
  orphan_note_ = "the database file was replaced by another file";
  return false;
}

// Counts every row this store wrote as lost (they went with db_'s file) and
// closes db_.
void Store::give_up_file() {
  std::uint64_t lost = 0;
  {
    std::lock_guard lock(mutex_);
    lost = stats_.rows_written;
    stats_.rows_written = 0;
    stats_.rows_dropped += lost;
    stats_.rows_lost += lost;
    orphan_note_ += " (" + std::to_string(lost) + " rows of this store went with it)";
    if (lost > 0) note_drop(Drop::lost, path_.string() + ": " + orphan_note_);
  }
  close_orphan();
}

// Closes a connection whose file is no longer at path_. What the WAL holds
// is checkpointed into that file first (it may live on under another name).
// SQLite does not checkpoint or delete the -wal and -shm of a moved file on
// close, so ours would stay at path_-wal: whatever file gets the name next
// would have our WAL replayed into it. They are removed, but only when they
// are still the files we opened. The caller holds db_mutex_.
void Store::close_orphan() {
  db_->conn.exec_noexcept("PRAGMA wal_checkpoint(TRUNCATE)");
  db_->conn.no_checkpoint_on_close();
  const std::optional<FileId> wal = db_->wal, shm = db_->shm;
  db_.reset();
  for (const auto& [suffix, at_open] : {std::pair{"-wal", wal}, std::pair{"-shm", shm}}) {
    const fs::path p = sibling(path_, suffix);
    std::error_code ignored;
    if (at_open && identity(p) == at_open) fs::remove(p, ignored);
  }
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
