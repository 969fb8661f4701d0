#include "server/store/log_reader.hpp"

#include <sqlite3.h>

#include <memory>

namespace crowddrone::server {

namespace {

struct Conn {
  sqlite3* db = nullptr;
  std::string name;
  explicit Conn(const std::filesystem::path& file) : name(file.string()) {
    if (!std::filesystem::exists(file)) throw StoreError(name + ": no such database");
    if (sqlite3_open_v2(file.c_str(), &db, SQLITE_OPEN_READONLY, nullptr) != SQLITE_OK)
      throw StoreError(name + ": cannot open the database: " + sqlite3_errmsg(db));
  }
  ~Conn() { sqlite3_close(db); }
  Conn(const Conn&) = delete;
  Conn& operator=(const Conn&) = delete;

  template <class F>
  void each(const std::string& sql, std::int64_t run, F&& row) {
    sqlite3_stmt* s = nullptr;
    if (sqlite3_prepare_v2(db, sql.c_str(), -1, &s, nullptr) != SQLITE_OK)
      throw StoreError(name + ": not a CrowdDrone log (" + sqlite3_errmsg(db) + ")");
    std::unique_ptr<sqlite3_stmt, int (*)(sqlite3_stmt*)> guard(s, sqlite3_finalize);
    if (run >= 0) sqlite3_bind_int64(s, 1, run);
    int rc;
    while ((rc = sqlite3_step(s)) == SQLITE_ROW) row(s);
    if (rc != SQLITE_DONE) throw StoreError(name + ": " + sqlite3_errmsg(db));
  }
};

std::string text(sqlite3_stmt* s, int col) {
  const unsigned char* t = sqlite3_column_text(s, col);
  return t != nullptr ? reinterpret_cast<const char*>(t) : "";
}

sim::EventKind event_kind(const std::string& k) {
  for (auto e :
       {sim::EventKind::ring_passed, sim::EventKind::wall_spawned, sim::EventKind::goal_reached,
        sim::EventKind::collision, sim::EventKind::member_left})
    if (sim::to_string(e) == k) return e;
  return sim::EventKind::member_left;
}

}  // namespace

std::vector<std::int64_t> list_runs(const std::filesystem::path& db) {
  Conn c(db);
  std::vector<std::int64_t> ids;
  c.each("SELECT id FROM runs ORDER BY id", -1,
         [&](sqlite3_stmt* s) { ids.push_back(sqlite3_column_int64(s, 0)); });
  return ids;
}

StoredRun load_run(const std::filesystem::path& db, std::int64_t id) {
  Conn c(db);
  StoredRun r;
  bool found = false;
  c.each(
      "SELECT id, scenario, aggregator, params, mode, IFNULL(outcome, ''), seed, "
      "IFNULL(duration_s, -1) FROM runs WHERE id = ?",
      id, [&](sqlite3_stmt* s) {
        found = true;
        r.id = sqlite3_column_int64(s, 0);
        r.scenario = text(s, 1);
        r.aggregator = text(s, 2);
        r.params_json = text(s, 3);
        r.mode = text(s, 4);
        r.outcome = text(s, 5);
        r.seed = sqlite3_column_int64(s, 6);
        r.duration_s = sqlite3_column_double(s, 7);
      });
  if (!found) throw StoreError(c.name + ": no run " + std::to_string(id));
  c.each("SELECT t, worker, action FROM votes WHERE run = ? AND accepted ORDER BY rowid", id,
         [&](sqlite3_stmt* s) {
           r.log.votes.push_back({sqlite3_column_double(s, 0),
                                  static_cast<agg::MemberId>(sqlite3_column_int64(s, 1)),
                                  agg::parse_action(text(s, 2)).value_or(agg::Action::forward)});
         });
  c.each("SELECT t, linear, angular FROM decisions WHERE run = ? ORDER BY rowid", id,
         [&](sqlite3_stmt* s) {
           r.log.decisions.push_back(
               {sqlite3_column_double(s, 0), {sqlite3_column_int(s, 1), sqlite3_column_int(s, 2)}});
         });
  c.each(
      "SELECT t, x, y, z, yaw, vx, vy, vz, yaw_rate, linear, angular, executing "
      "FROM trajectory WHERE run = ? ORDER BY rowid",
      id, [&](sqlite3_stmt* s) {
        sim::Sample x;
        x.t_s = sqlite3_column_double(s, 0);
        x.position_m = {sqlite3_column_double(s, 1), sqlite3_column_double(s, 2),
                        sqlite3_column_double(s, 3)};
        x.yaw_rad = sqlite3_column_double(s, 4);
        x.velocity_mps = {sqlite3_column_double(s, 5), sqlite3_column_double(s, 6),
                          sqlite3_column_double(s, 7)};
        x.yaw_rate_rps = sqlite3_column_double(s, 8);
        x.executed = {sqlite3_column_int(s, 9), sqlite3_column_int(s, 10)};
        x.executing = sqlite3_column_int(s, 11) != 0;
        r.log.samples.push_back(x);
      });
  c.each("SELECT t, kind, idx, data FROM events WHERE run = ? ORDER BY rowid", id,
         [&](sqlite3_stmt* s) {
           r.log.events.push_back({sqlite3_column_double(s, 0), event_kind(text(s, 1)),
                                   sqlite3_column_int(s, 2), text(s, 3)});
         });
  if (r.duration_s < 0) r.duration_s = r.log.samples.empty() ? 0 : r.log.samples.back().t_s;
  return r;
}

}  // namespace crowddrone::server
