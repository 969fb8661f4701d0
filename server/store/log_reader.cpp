// The log reader (log_reader.hpp) on the store's SQLite wrapper: read-only,
// one query per table, rows by name.
#include "server/store/log_reader.hpp"

#include <sqlite3.h>

#include <algorithm>
#include <map>
#include <optional>
#include <string_view>
#include <vector>

namespace crowddrone::server {

namespace {

sqlite::Connection open_log(const std::filesystem::path& file) {
  if (!std::filesystem::exists(file)) throw StoreError(file.string() + ": no such database");
  return sqlite::Connection::open(file, SQLITE_OPEN_READONLY);
}

/// Runs `sql` (with the run id as its one parameter when `run` >= 0) and
/// calls `row` for each result row. A query that does not prepare means the
/// file is not a CrowdDrone log.
template <class F>
void each(sqlite::Connection& c, std::string_view sql, std::int64_t run, F&& row) {
  std::optional<sqlite::Statement> s;
  try {
    s.emplace(c.prepare(sql));
  } catch (const StoreError& e) {
    throw StoreError(c.file() + ": not a CrowdDrone log (" + c.errmsg() + ")", e.code);
  }
  if (run >= 0) s->bind(1, run);
  while (s->step()) row(*s);
}

/// The simulator's kind of that name, over every sim::EventKind (the
/// enumerators run from 0 until to_string() no longer knows one).
std::optional<sim::EventKind> event_kind(std::string_view name) {
  for (int k = 0;; ++k) {
    const auto kind = static_cast<sim::EventKind>(k);
    const std::string_view known = sim::to_string(kind);
    if (known == "?") return std::nullopt;
    if (known == name) return kind;
  }
}

}  // namespace

std::vector<std::int64_t> list_runs(const std::filesystem::path& db) {
  sqlite::Connection c = open_log(db);
  std::vector<std::int64_t> ids;
  each(c, "SELECT id FROM runs ORDER BY id", -1,
       [&](const sqlite::Statement& s) { ids.push_back(s.int64(0)); });
  return ids;
}

sqlite::Connection open_run_log(const std::filesystem::path& db) {
  sqlite::Connection c = open_log(db);
  c.busy_timeout(2000);  // a Store checkpointing the WAL at that moment
  return c;
}

bool read_run(sqlite::Connection& c, std::int64_t id, StoredRun& r) {
  bool found = false;
  each(c,
       "SELECT id, scenario, aggregator, params, mode, IFNULL(outcome, ''), seed, "
       "IFNULL(duration_s, -1) FROM runs WHERE id = ?",
       id, [&](const sqlite::Statement& s) {
         found = true;
         r.id = s.int64(0);
         r.scenario = s.text(1);
         r.aggregator = s.text(2);
         r.params_json = s.text(3);
         r.mode = s.text(4);
         r.outcome = s.text(5);
         r.seed = s.int64(6);
         r.duration_s = s.real(7);
       });
  return found;
}

namespace {

// One table's rows of a run, whole statements with the run and the cursor
// bound: `first` from the start (on the (run, t) index), `after` past the
// cursor's rowid (the unary + keeps SQLite off that index, which would
// rescan the run).
struct RowQuery {
  std::string_view first, after;
};
constexpr RowQuery votes_query{
    "SELECT rowid, t, worker, action FROM votes WHERE run = ?1 AND accepted ORDER BY rowid",
    "SELECT rowid, t, worker, action FROM votes WHERE +run = ?1 AND rowid > ?2 AND accepted "
    "ORDER BY rowid"};
constexpr RowQuery decisions_query{
    "SELECT rowid, t, linear, angular FROM decisions WHERE run = ?1 ORDER BY rowid",
    "SELECT rowid, t, linear, angular FROM decisions WHERE +run = ?1 AND rowid > ?2 "
    "ORDER BY rowid"};
constexpr RowQuery trajectory_query{
    "SELECT rowid, t, x, y, z, yaw, vx, vy, vz, yaw_rate, linear, angular, executing "
    "FROM trajectory WHERE run = ?1 ORDER BY rowid",
    "SELECT rowid, t, x, y, z, yaw, vx, vy, vz, yaw_rate, linear, angular, executing "
    "FROM trajectory WHERE +run = ?1 AND rowid > ?2 ORDER BY rowid"};
constexpr RowQuery events_query{
    "SELECT rowid, t, kind, idx, data FROM events WHERE run = ?1 ORDER BY rowid",
    "SELECT rowid, t, kind, idx, data FROM events WHERE +run = ?1 AND rowid > ?2 ORDER BY rowid"};

}  // namespace

void read_run_rows(sqlite::Connection& c, std::int64_t id, RunCursor& cursor, StoredRun& r) {
  const auto rows = [&](const RowQuery& q, std::int64_t& last, auto&& row) {
    std::optional<sqlite::Statement> s;
    try {
      s.emplace(c.prepare(last == 0 ? q.first : q.after));
    } catch (const StoreError& e) {
      throw StoreError(c.file() + ": not a CrowdDrone log (" + c.errmsg() + ")", e.code);
    }
    s->bind(1, id);
    if (last != 0) s->bind(2, last);
    while (s->step()) {
      last = s->int64(0);
      row(*s);
    }
  };
  rows(votes_query, cursor.votes, [&](const sqlite::Statement& s) {
    r.log.votes.push_back({s.real(1), static_cast<agg::MemberId>(s.int64(2)),
                           agg::parse_action(s.text(3)).value_or(agg::Action::forward)});
  });
  rows(decisions_query, cursor.decisions, [&](const sqlite::Statement& s) {
    r.log.decisions.push_back({s.real(1), {s.integer(2), s.integer(3)}});
  });
  rows(trajectory_query, cursor.trajectory, [&](const sqlite::Statement& s) {
    sim::Sample x;
    x.t_s = s.real(1);
    x.position_m = {s.real(2), s.real(3), s.real(4)};
    x.yaw_rad = s.real(5);
    x.velocity_mps = {s.real(6), s.real(7), s.real(8)};
    x.yaw_rate_rps = s.real(9);
    x.executed = {s.integer(10), s.integer(11)};
    x.executing = s.integer(12) != 0;
    r.log.samples.push_back(x);
  });
  rows(events_query, cursor.events, [&](const sqlite::Statement& s) {
    const std::string name = s.text(2);
    const std::optional<sim::EventKind> kind = event_kind(name);
    if (!kind) {
      ++r.skipped_events[name];  // never guessed: replay would fly it as something else
      return;
    }
    r.log.events.push_back({s.real(1), *kind, s.integer(3), s.text(4)});
  });
}

namespace {

// The members' video lag (StoredRun::view_delay_s); nothing where the file
// has no video_lag table (schema < 6).
void read_view_delays(sqlite::Connection& c, std::int64_t id, StoredRun& r) {
  bool table = false;
  each(c, "SELECT 1 FROM sqlite_master WHERE type = 'table' AND name = 'video_lag'", -1,
       [&](const sqlite::Statement&) { table = true; });
  if (!table) return;
  std::map<agg::MemberId, std::vector<double>> lags;
  each(c,
       "SELECT w.worker, v.lag_p50_ms FROM video_lag v JOIN workers w ON w.run = v.run AND "
       "w.name = v.worker WHERE v.run = ? AND v.lag_p50_ms IS NOT NULL ORDER BY v.rowid",
       id, [&](const sqlite::Statement& s) {
         lags[static_cast<agg::MemberId>(s.int64(0))].push_back(s.real(1) / 1000);
       });
  for (auto& [member, v] : lags) {
    std::sort(v.begin(), v.end());
    const std::size_t n = v.size();
    r.view_delay_s[member] = n % 2 ? v[n / 2] : (v[n / 2 - 1] + v[n / 2]) / 2;
  }
}

}  // namespace

StoredRun load_run(const std::filesystem::path& db, std::int64_t id) {
  sqlite::Connection c = open_log(db);
  StoredRun r;
  if (!read_run(c, id, r)) throw StoreError(c.file() + ": no run " + std::to_string(id));
  RunCursor from_start;
  read_run_rows(c, id, from_start, r);
  read_view_delays(c, id, r);
  if (r.duration_s < 0) r.duration_s = r.log.samples.empty() ? 0 : r.log.samples.back().t_s;
  return r;
}

}  // namespace crowddrone::server
