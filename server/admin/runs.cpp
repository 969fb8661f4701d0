#include "server/admin/runs.hpp"

#include <algorithm>
#include <set>

#include <sqlite3.h>
#include "server/lab/report.hpp"
#include "server/lab/statistics.hpp"

#include "server/store/log_reader.hpp"
#include "server/store/run_params.hpp"
#include "server/store/sqlite.hpp"
#include "sim/arena.hpp"

namespace crowddrone::server::admin {

using nlohmann::json;

namespace {

json rect(const sim::Rect& r) { return {{"x0", r.x0}, {"y0", r.y0}, {"x1", r.x1}, {"y1", r.y1}}; }

json optional_number(const std::optional<double>& v) { return v ? json(*v) : json(nullptr); }

// The row of one run in the runs list.
json run_row(const StoredRun& s, const sim::Metrics& m) {
  std::set<agg::MemberId> voters;
  for (const sim::VoteRecord& v : s.log.votes) voters.insert(v.member);
  return {{"id", s.id},
          {"scenario", s.scenario},
          {"aggregator", s.aggregator},
          {"mode", s.mode},
          {"outcome", s.outcome.empty() ? json(nullptr) : json(s.outcome)},
          {"duration_s", s.duration_s},
          {"votes", s.log.votes.size()},
          {"voters", voters.size()},
          {"decisions", s.log.decisions.size()},
          {"metrics", metrics_json(m)}};
}

}  // namespace

json box_json(const sim::Box& b) {
  return {{"x0", b.centre.x - b.size.x / 2},
          {"y0", b.centre.y - b.size.y / 2},
          {"x1", b.centre.x + b.size.x / 2},
          {"y1", b.centre.y + b.size.y / 2}};
}

json scenario_json(const sim::Scenario& sc) {
  json rings = json::array();
  for (const sim::Ring& r : sc.rings)
    rings.push_back({{"id", r.id}, {"x", r.centre.x}, {"y", r.centre.y}, {"yaw", r.yaw_rad}});
  json path = json::array();
  for (const sim::Vec2& p : sc.optimal_path()) path.push_back({p.x, p.y});
  json triggers = json::array();
  for (const sim::Trigger& t : sc.triggers)
    triggers.push_back({{"x0", t.x0_m}, {"x1", t.x1_m}, {"spawn_x", t.spawn_x_m}});
  const bool has_goal = !sc.triggers.empty() || sc.goal_region.x1 > sc.goal_region.x0;
  return {{"name", sc.name},
          {"kind", sc.kind},
          {"interior", rect(sc.interior)},
          {"rings", rings},
          {"ring_radius_m", sc.ring_radius_m},
          {"path", path},
          {"path_closed", sc.optimal_path_closed()},
          {"start", {{"x", sc.start.x}, {"y", sc.start.y}}},
          {"goal", has_goal ? json{{"x", sc.goal.x}, {"y", sc.goal.y}} : json(nullptr)},
          {"goal_region", has_goal ? rect(sc.goal_region) : json(nullptr)},
          {"triggers", triggers}};
}

json metrics_json(const sim::Metrics& m) {
  json j = json::object();
  for (const MetricInfo& info : paper_metrics()) j[info.key] = optional_number(info.get(m));
  return j;
}

json metric_list() {
  json list = json::array();
  for (const MetricInfo& m : paper_metrics())
    list.push_back({{"key", m.key}, {"title", m.title}, {"unit", m.unit}});
  return list;
}

RunCatalog::RunCatalog(std::filesystem::path db,
                       std::function<const sim::Scenario&(const std::string&)> scenario)
    : db_(std::move(db)), scenario_(std::move(scenario)) {}

bool RunCatalog::has(std::int64_t id) {
  std::error_code ec;
  if (!std::filesystem::exists(db_, ec)) return false;
  sqlite::Connection c = open_run_log(db_);
  StoredRun r;
  return read_run(c, id, r);
}

json RunCatalog::list() {
  json runs = json::array();
  // Values of each metric by (scenario, aggregator), for the summary.
  std::map<std::pair<std::string, std::string>, std::map<std::string, std::vector<double>>> groups;
  std::error_code ec;
  const std::vector<std::int64_t> ids =
      std::filesystem::exists(db_, ec) ? list_runs(db_) : std::vector<std::int64_t>{};
  for (const std::int64_t id : ids) {
    json row;
    const auto now = std::chrono::steady_clock::now();
    {
      std::lock_guard lock(mutex_);
      if (auto it = ended_.find(id); it != ended_.end()) row = it->second;
      // A run not ended (being flown, or cut off by a crash) is read again,
      // but at most every few seconds however often the list is asked for.
      if (auto it = open_.find(id);
          row.is_null() && it != open_.end() && now - it->second.first < open_for)
        row = it->second.second;
    }
    if (row.is_null()) {
      const StoredRun s = load_run(db_, id);
      const sim::Metrics m = sim::compute_metrics(
          scenario_(s.scenario), decode(s.params_json).arena.hold_s, s.duration_s, s.log);
      row = run_row(s, m);
      std::lock_guard lock(mutex_);
      if (!s.outcome.empty()) {
        ended_[id] = row;
        open_.erase(id);
      } else {
        open_[id] = {now, row};
      }
    }
    auto& g = groups[{row["scenario"].get<std::string>(), row["aggregator"].get<std::string>()}];
    for (const auto& [key, value] : row["metrics"].items())
      if (value.is_number()) g[key].push_back(value.get<double>());
    runs.push_back(std::move(row));
  }
  json summary = json::array();
  for (const auto& [group, metrics] : groups)
    for (const auto& [key, values] : metrics) {
      const stats::Summary s = stats::summarize(values);
      summary.push_back({{"scenario", group.first},
                         {"aggregator", group.second},
                         {"metric", key},
                         {"mean", s.mean},
                         {"ci95_half", s.ci95_half},
                         {"n", s.n}});
    }
  return {{"metrics", metric_list()}, {"runs", runs}, {"summary", summary}};
}

json RunCatalog::detail(std::int64_t id) {
  const StoredRun s = load_run(db_, id);
  const sim::Scenario& sc = scenario_(s.scenario);
  const sim::Metrics m =
      sim::compute_metrics(sc, decode(s.params_json).arena.hold_s, s.duration_s, s.log);
  json trajectory = json::array();
  const std::size_t n = s.log.samples.size();
  const std::size_t every = std::max<std::size_t>(1, (n + 1999) / 2000);
  std::vector<sim::Vec2> trail;
  trail.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    const sim::Sample& x = s.log.samples[i];
    trail.push_back(x.position_m.xy());
    if (i % every == 0 || i + 1 == n)
      trajectory.push_back({x.t_s, x.position_m.x, x.position_m.y, x.yaw_rad});
  }
  json walls = json::array();
  for (const sim::Box& b : sim::walls_along(sc, trail, static_cast<std::uint64_t>(s.seed)))
    walls.push_back(box_json(b));
  json votes = json::array();
  for (const sim::VoteRecord& v : s.log.votes)
    votes.push_back({v.t_s, v.member, agg::to_string(v.action)});
  json decisions = json::array();
  for (const sim::DecisionRecord& d : s.log.decisions)
    decisions.push_back({d.t_s, d.decision.linear, d.decision.angular});
  json events = json::array();
  double mark = -1;
  for (const sim::Event& e : s.log.events) {
    if (e.kind == sim::EventKind::wall_spawned && mark < 0) mark = e.t_s;
    events.push_back({{"t", e.t_s},
                      {"kind", sim::to_string(e.kind)},
                      {"data", json::parse(e.data.empty() ? "{}" : e.data, nullptr, false)}});
  }
  // Figure 4: around the first wall, as the lab's report draws it; without
  // walls, 30 s in the middle of the run.
  double t0 = 0, t1 = 0;
  if (mark >= 0) {
    t0 = std::max(0.0, mark - 4);
    t1 = mark + 6;
  } else {
    t0 = std::max(0.0, s.duration_s / 2 - 15);
    t1 = std::min(s.duration_s, t0 + 30);
  }
  json members = json::array();
  json leaders = json::array();  // [t, member or null] where the leader changes
  {
    sqlite::Connection c = sqlite::Connection::open(db_, SQLITE_OPEN_READONLY);
    c.busy_timeout(2000);
    sqlite::Statement l = c.prepare(
        "SELECT t, MAX(CASE WHEN leader THEN worker END) FROM weights WHERE run = ? "
        "GROUP BY t ORDER BY t");
    l.bind(1, id);
    json current = -1;  // none yet
    while (l.step()) {
      const json who = l.is_null(1) ? json(nullptr) : json(l.int64(1));
      if (who == current) continue;
      leaders.push_back({l.real(0), who});
      current = who;
    }
    sqlite::Statement q =
        c.prepare("SELECT worker, name, kind FROM workers WHERE run = ? ORDER BY worker");
    q.bind(1, id);
    while (q.step())
      members.push_back({{"id", q.int64(0)}, {"name", q.text(1)}, {"kind", q.text(2)}});
  }
  return {
      {"run", run_row(s, m)},
      {"scenario", scenario_json(sc)},
      {"trajectory", trajectory},
      {"walls", walls},
      {"votes", votes},
      {"decisions", decisions},
      {"events", events},
      {"members", members},
      {"leaders", leaders},
      {"figure4", {{"t0", t0}, {"t1", t1}, {"mark_t", mark >= 0 ? json(mark) : json(nullptr)}}}};
}

}  // namespace crowddrone::server::admin
