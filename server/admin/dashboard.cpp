#include "server/admin/dashboard.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <fstream>
#include <sstream>
#include <unordered_map>

#include "server/admin/export.hpp"
#include "server/live/log.hpp"
#include "server/study/phases.hpp"

namespace crowddrone::server::admin {

using nlohmann::json;

namespace {

constexpr std::string_view api_prefix = "/api/admin/";

double steady_s() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

double round_to(double x, double step) { return std::round(x / step) * step; }

// Text that came from outside (a workerId, a reason) may not be UTF-8: it is
// sent with U+FFFD in its place, never as an exception.
std::string dump(const json& j) { return j.dump(-1, ' ', false, json::error_handler_t::replace); }

HttpResponse json_response(int status, const json& body) {
  HttpResponse r;
  r.status = status;
  r.content_type = "application/json";
  r.body = dump(body);
  return r;
}

HttpResponse failure(int status, const std::string& error) {
  return json_response(status, {{"ok", false}, {"error", error}});
}

std::string read_file(const std::filesystem::path& file) {
  std::ifstream in(file, std::ios::binary);
  if (!in) return {};
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

std::optional<std::int64_t> parse_int(std::string_view text) {
  std::int64_t v = 0;
  const auto r = std::from_chars(text.data(), text.data() + text.size(), v);
  if (r.ec != std::errc() || r.ptr != text.data() + text.size()) return std::nullopt;
  return v;
}

// A string field of a control's body: nullopt when absent or not a string.
std::optional<std::string> text_field(const json& body, const char* key) {
  const auto it = body.find(key);
  if (it == body.end() || !it->is_string()) return std::nullopt;
  return it->get<std::string>();
}

enum class Kind { boolean, string, integer, array };

// The fields each control takes, with their types: anything else is a 400,
// so that a misspelt field ("release_loby") is never silently ignored.
struct Field {
  std::string_view key;
  Kind kind;
};
struct Shape {
  std::string_view action;
  std::vector<Field> fields;
};
const std::vector<Shape>& shapes() {
  static const std::vector<Shape> all = {
      {"call", {}},
      {"start", {{"scenario", Kind::string}, {"aggregator", Kind::string}}},
      {"next", {}},
      {"end", {{"release_lobby", Kind::boolean}}},
      {"aggregator", {{"name", Kind::string}}},
      {"hold", {{"on", Kind::boolean}}},
      {"kick", {{"member", Kind::integer}, {"assignment", Kind::string}, {"reason", Kind::string}}},
      {"ban", {{"worker", Kind::string}, {"reason", Kind::string}}},
      {"plan", {{"runs", Kind::array}}},
  };
  return all;
}

std::optional<std::string> check_shape(std::string_view action, const json& body) {
  const auto shape = std::find_if(shapes().begin(), shapes().end(),
                                  [&](const Shape& s) { return s.action == action; });
  if (shape == shapes().end()) return "no such control";
  for (const auto& item : body.items()) {
    const std::string& key = item.key();
    const json& value = item.value();
    const auto f = std::find_if(shape->fields.begin(), shape->fields.end(),
                                [&](const Field& x) { return x.key == key; });
    if (f == shape->fields.end()) {
      std::string takes;
      for (const Field& x : shape->fields)
        takes += (takes.empty() ? "" : ", ") + std::string(x.key);
      return "unknown field '" + key + "' (" + std::string(action) + " takes " +
             (takes.empty() ? "none" : takes) + ")";
    }
    const bool fits = (f->kind == Kind::boolean && value.is_boolean()) ||
                      (f->kind == Kind::string && value.is_string()) ||
                      (f->kind == Kind::integer && value.is_number_integer()) ||
                      (f->kind == Kind::array && value.is_array());
    if (!fits) {
      constexpr std::string_view kinds[] = {"true or false", "a string", "a whole number",
                                            "a list"};
      return "'" + key + "' must be " + std::string(kinds[static_cast<int>(f->kind)]);
    }
  }
  return std::nullopt;
}

std::optional<std::string> check_aggregator(const std::string& name) {
  const auto names = agg::aggregator_names();
  if (std::find(names.begin(), names.end(), name) != names.end()) return std::nullopt;
  std::string all;
  for (const std::string_view n : names) all += (all.empty() ? "" : ", ") + std::string(n);
  return "no aggregator '" + name + "' (one of " + all + ")";
}

constexpr std::string_view reads[] = {"overview", "runs", "run", "export"};

}  // namespace

Dashboard::Dashboard(Sources sources, std::string token, Gate::Limits limits, Keep keep)
    : src_(std::move(sources)),
      gate_(std::move(token), limits),
      catalog_(src_.config.database, src_.scenario),
      bots_(src_.config.run.bots.empty()
                ? 0
                : static_cast<int>(sim::parse_crowd(src_.config.run.bots).size())),
      keep_(keep) {}

Dashboard::~Dashboard() { stop(); }

void Dashboard::start() {
  clock_ = std::jthread([this](const std::stop_token& stop) {
    while (!stop.stop_requested()) {
      try {
        tick();
      } catch (const std::exception& e) {
        log().warn("admin: the live view failed: {}", e.what());
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(250));
    }
  });
}

void Dashboard::stop() {
  if (!clock_.joinable()) return;
  clock_.request_stop();
  clock_.join();
}

AdminAuth Dashboard::authorize(std::string_view token, const std::string& address) {
  const AdminAuth a = gate_.check(token, address, steady_s());
  if (a != AdminAuth::ok)
    log().warn("admin: {} from {} (WebSocket)",
               token.empty()             ? "no token"
               : a == AdminAuth::limited ? "a token refused unread (too many wrong ones)"
                                         : "a wrong token",
               address);
  return a;
}

// ---------------------------------------------------------------- live view

void Dashboard::follow(const LiveState& st) {
  if (st.run != following_) {
    following_ = st.run;
    rows_ = {};
    cursor_ = {};
    votes_sent_ = decisions_sent_ = samples_sent_ = 0;
    scenario_sent_ = false;
    last_vote_.clear();
    metrics_ = nullptr;
    metrics_at_ = -1;
    leaders_.clear();
    trimmed_ = false;
  }
  // The leader's changes, as the state showed them (for a hello's timeline).
  const std::optional<agg::MemberId> leader = st.shared.leader;
  if (leaders_.empty() || leaders_.back().second != leader)
    leaders_.emplace_back(st.shared.t_s, leader);
  while (leaders_.size() > 1 && leaders_[1].first < st.shared.t_s - window_s) leaders_.pop_front();
  if (following_ <= 0) return;
  const std::size_t before = rows_.log.votes.size();
  try {
    if (!log_) log_.emplace(open_run_log(src_.config.database));
    read_run_rows(*log_, following_, cursor_, rows_);
    log_error_.clear();
  } catch (const StoreError& e) {
    log_.reset();  // opened again at the next tick
    log_error_ = e.what();
  }
  for (std::size_t i = before; i < rows_.log.votes.size(); ++i)
    last_vote_[rows_.log.votes[i].member] = rows_.log.votes[i];
  const double t = st.shared.t_s;
  trim(t);
  if (st.scenario != nullptr && !trimmed_ && (metrics_at_ < 0 || t - metrics_at_ >= 1)) {
    metrics_ = metrics_json(
        sim::compute_metrics(*st.scenario, src_.config.run.arena.hold_s, t, rows_.log));
    metrics_at_ = t;
  }
}

// A run longer than the dashboard keeps (a demo runs until stopped): only the
// window's votes and decisions (at most half the cap) and the newer half of
// the trail stay, and the
// metrics of the run so far are no longer recomputed (the runs list has them
// from the log). Memory stays bounded, whatever the run's length.
void Dashboard::trim(double t_now) {
  sim::RunLog& log = rows_.log;
  if (log.votes.size() <= keep_.votes && log.decisions.size() <= keep_.votes &&
      log.samples.size() <= keep_.samples && log.events.size() <= keep_.votes)
    return;
  trimmed_ = true;
  const auto drop = [](auto& rows, std::size_t n, std::size_t& sent) {
    rows.erase(rows.begin(), rows.begin() + static_cast<std::ptrdiff_t>(n));
    sent -= std::min(sent, n);
  };
  // What is older than the window goes, and at least down to half the cap.
  const auto surplus = [&](const auto& rows) {
    const auto old = static_cast<std::size_t>(
        std::partition_point(rows.begin(), rows.end(),
                             [&](const auto& r) { return r.t_s < t_now - window_s; }) -
        rows.begin());
    return std::max(old, rows.size() - std::min(rows.size(), keep_.votes / 2));
  };
  drop(log.votes, surplus(log.votes), votes_sent_);
  drop(log.decisions, surplus(log.decisions), decisions_sent_);
  if (log.samples.size() > keep_.samples / 2)
    drop(log.samples, log.samples.size() - keep_.samples / 2, samples_sent_);
  std::size_t unsent = 0;  // events are not sent one by one: nothing to count
  if (log.events.size() > keep_.votes / 2)
    drop(log.events, log.events.size() - keep_.votes / 2, unsent);
  rows_.skipped_events.clear();
}

json Dashboard::crowd_json(const LiveState& st, const std::vector<WorkerInfo>& infos) {
  const double t_now = st.shared.t_s;
  std::unordered_map<agg::MemberId, int> recent;
  const auto& votes = rows_.log.votes;
  for (auto it = votes.rbegin(); it != votes.rend() && it->t_s >= t_now - window_s; ++it)
    ++recent[it->member];
  const double span_min = std::max(1.0, std::min(window_s, t_now)) / 60.0;
  const auto member_fields = [&](json& r, agg::MemberId id) {
    r["member"] = id;
    const auto n = recent.find(id);
    r["votes_per_min"] = round_to((n == recent.end() ? 0 : n->second) / span_min, 0.1);
    const auto last = last_vote_.find(id);
    r["last_vote"] =
        last == last_vote_.end()
            ? json(nullptr)
            : json{{"t", last->second.t_s}, {"action", agg::to_string(last->second.action)}};
    const auto m = st.members.find(id);
    r["weight"] = m == st.members.end() ? json(nullptr) : json(round_to(m->second.weight, 0.001));
    r["leader"] = st.shared.leader == id;
  };
  std::vector<json> rows;
  const auto connection = [](json& r, const WorkerInfo* w) {
    r["latency_ms"] =
        w != nullptr && w->latency_ms >= 0 ? json(round_to(w->latency_ms, 0.01)) : json(nullptr);
    r["connected_s"] = w != nullptr ? json(std::floor(w->connected_s)) : json(nullptr);
    const bool lag = w != nullptr && w->video_lag_p50_ms >= 0;
    r["video_lag_ms"] = lag ? json{{"p50", std::round(w->video_lag_p50_ms)},
                                   {"p95", std::round(w->video_lag_p95_ms)},
                                   {"fps", round_to(w->video_fps, 0.1)}}
                            : json(nullptr);
  };
  if (src_.lobby != nullptr) {
    std::unordered_map<std::string, const WorkerInfo*> by_assignment;
    for (const WorkerInfo& w : infos) by_assignment[w.assignment] = &w;
    for (const study::Lobby::AssignmentView& a : src_.lobby->assignments(study::unix_now())) {
      json r{{"name", a.worker},
             {"assignment", a.assignment},
             {"kind", "human"},
             {"phase", study::to_string(a.phase)},
             {"pay_usd", a.earned_usd},
             {"alert", a.alert ? json(*a.alert ? "on" : "off") : json(nullptr)},
             {"missed_calls", a.missed_calls}};
      member_fields(r, a.member);
      const auto w = by_assignment.find(a.assignment);
      connection(r, w == by_assignment.end() ? nullptr : w->second);
      rows.push_back(std::move(r));
    }
  } else {
    for (const WorkerInfo& w : infos) {
      if (!w.joined) continue;
      json r{{"name", w.name.empty() ? "anonymous-" + std::to_string(w.member) : w.name},
             {"assignment", ""},
             {"kind", "human"},
             {"phase", "flying"},
             {"pay_usd", nullptr},
             {"alert", nullptr},
             {"missed_calls", 0}};
      member_fields(r, w.member);
      connection(r, &w);
      rows.push_back(std::move(r));
    }
  }
  for (int i = 0; i < bots_; ++i) {
    json r{{"name", "bot-" + std::to_string(i)},
           {"assignment", ""},
           {"kind", "bot"},
           {"phase", st.active ? "flying" : "lobby"},
           {"pay_usd", nullptr},
           {"alert", nullptr},
           {"missed_calls", 0}};
    member_fields(r, static_cast<agg::MemberId>(i));
    connection(r, nullptr);
    rows.push_back(std::move(r));
  }
  if (rows.size() > max_crowd_rows) {  // the most active, flyers first
    std::partial_sort(rows.begin(), rows.begin() + max_crowd_rows, rows.end(),
                      [](const json& a, const json& b) {
                        const bool fa = a["phase"] == "flying", fb = b["phase"] == "flying";
                        if (fa != fb) return fa;
                        return a["votes_per_min"].get<double>() > b["votes_per_min"].get<double>();
                      });
    rows.resize(max_crowd_rows);
  }
  return rows;
}

json Dashboard::lobby_json() const {
  if (src_.lobby == nullptr) return nullptr;
  const study::Lobby::Stats s = src_.lobby->stats();
  const study::Lobby::PlanView p = src_.lobby->plan();
  json plan = json::array();
  for (std::size_t i = 0; i < p.runs.size(); ++i) {
    const int k = static_cast<int>(i);
    plan.push_back({{"scenario", p.runs[i].scenario},
                    {"aggregator", p.runs[i].aggregator},
                    {"duration_s", p.runs[i].duration_s},
                    {"state", p.current < 0 || k > p.current ? "next"
                              : k == p.current               ? "flying"
                                                             : "flown"}});
  }
  return {{"flight", s.flight},
          {"phases", s.phases},
          {"target", src_.config.study.lobby_target},
          {"run_index", s.run_index},
          {"runs", s.runs},
          {"bots", s.bots},
          {"plan", plan}};
}

json Dashboard::live_json(const LiveState& st, bool whole) {
  const protocol::State& s = st.shared;
  json run{{"id", st.run},
           {"scenario", s.scenario},
           {"aggregator", st.aggregator},
           {"active", st.active},
           {"held", st.held},
           {"t_s", round_to(s.t_s, 0.01)},
           {"duration_s", nullptr},
           {"index", nullptr},
           {"of", nullptr},
           {"progress",
            {{"rings_passed", s.rings_passed},
             {"rings", st.scenario != nullptr ? st.scenario->path.size() : 0},
             {"next_ring", s.next_ring ? json(*s.next_ring) : json(nullptr)},
             {"distance_m", round_to(s.distance_m, 0.01)},
             {"walls", s.walls},
             {"collisions", s.collisions},
             {"finished", s.finished}}},
           {"metrics", metrics_},
           {"metrics_note", trimmed_ ? json("the run is longer than the dashboard keeps: its "
                                            "metrics are in the runs list once it ends")
                                     : json(nullptr)}};
  if (src_.lobby != nullptr) {
    const study::Lobby::PlanView p = src_.lobby->plan();
    if (p.current >= 0 && static_cast<std::size_t>(p.current) < p.runs.size()) {
      run["duration_s"] = p.runs[static_cast<std::size_t>(p.current)].duration_s;
      run["index"] = p.current;
      run["of"] = p.runs.size();
    }
  }
  json j{{"type", "live"}, {"seq", seq_}, {"run", std::move(run)}};
  if (st.scenario != nullptr && (whole || !scenario_sent_))
    j["scenario"] = scenario_json(*st.scenario);
  j["drone"] = {{"x", s.position_m.x},
                {"y", s.position_m.y},
                {"z", s.position_m.z},
                {"yaw", s.yaw_rad},
                {"executing", s.executing ? json{{"linear", s.executing->linear},
                                                 {"angular", s.executing->angular}}
                                          : json(nullptr)}};
  json walls = json::array();
  for (const sim::Box& b : st.progress.walls) walls.push_back(box_json(b));
  j["walls"] = std::move(walls);
  static const sim::RunLog nothing;
  const sim::RunLog& log =
      st.run == following_ ? rows_.log : nothing;  // hello before the next tick
  json trail = json::array();
  for (std::size_t i = whole ? 0 : samples_sent_; i < log.samples.size(); ++i)
    if (i % trail_stride == 0)
      trail.push_back(
          {log.samples[i].t_s, log.samples[i].position_m.x, log.samples[i].position_m.y});
  j["trail"] = std::move(trail);
  // The timeline: what is new, or (hello) the whole window.
  const double from_t = s.t_s - window_s;
  std::size_t v0 = votes_sent_, d0 = decisions_sent_;
  if (whole) {
    v0 = static_cast<std::size_t>(
        std::partition_point(log.votes.begin(), log.votes.end(),
                             [&](const sim::VoteRecord& v) { return v.t_s < from_t; }) -
        log.votes.begin());
    d0 = static_cast<std::size_t>(
        std::partition_point(log.decisions.begin(), log.decisions.end(),
                             [&](const sim::DecisionRecord& d) { return d.t_s < from_t; }) -
        log.decisions.begin());
  }
  json votes = json::array();
  for (std::size_t i = v0; i < log.votes.size(); ++i)
    votes.push_back({log.votes[i].t_s, log.votes[i].member, agg::to_string(log.votes[i].action)});
  j["votes"] = std::move(votes);
  json decisions = json::array();
  for (std::size_t i = d0; i < log.decisions.size(); ++i)
    decisions.push_back({log.decisions[i].t_s, log.decisions[i].decision.linear,
                         log.decisions[i].decision.angular});
  j["decisions"] = std::move(decisions);
  j["leader"] = s.leader ? json(*s.leader) : json(nullptr);
  if (whole) {  // the leader's spans in the window: where it changed, and who led at its start
    json leaders = json::array();
    if (st.run == following_)
      for (std::size_t i = 0; i < leaders_.size(); ++i) {
        const bool last_before = i + 1 < leaders_.size() && leaders_[i + 1].first < from_t;
        if (last_before) continue;
        const auto& [t, who] = leaders_[i];
        leaders.push_back({std::max(t, from_t), who ? json(*who) : json(nullptr)});
      }
    j["leaders"] = std::move(leaders);
  }
  const std::vector<WorkerInfo> infos = src_.workers ? src_.workers() : std::vector<WorkerInfo>{};
  j["crowd"] = crowd_json(st, infos);
  j["lobby"] = lobby_json();
  j["recruit"] = nullptr;
  if (src_.recruit)
    if (const std::optional<mturk::Recruiter::Stats> r = src_.recruit()) {
      const auto& phases = j["lobby"].is_object() ? j["lobby"]["phases"] : json::object();
      const int waiting = phases.value("lobby", 0) + phases.value("called", 0);
      j["recruit"] = {{"target", src_.config.study.lobby_target},
                      {"lobby", waiting},
                      {"hits_open", r->hits_open},
                      {"hits_posted", r->hits_posted},
                      {"assignments_posted", r->assignments_posted},
                      {"committed_usd", r->committed_usd},
                      {"budget_usd", src_.config.mturk.budget_usd},
                      {"last_error", r->last_error}};
    }
  const LiveRun::Stats rs = src_.run.stats();
  j["health"] = {{"workers", infos.size()},
                 {"viewers", src_.viewers ? src_.viewers() : 0},
                 {"votes_accepted", rs.votes_accepted},
                 {"votes_rejected", rs.votes_rejected},
                 {"latency_p99_us", rs.latency_p99_us},
                 {"log_error", log_error_}};
  if (!whole) {
    samples_sent_ = log.samples.size();
    votes_sent_ = log.votes.size();
    decisions_sent_ = log.decisions.size();
    scenario_sent_ = true;
  }
  return j;
}

std::shared_ptr<const std::string> Dashboard::tick() {
  const bool watched = !src_.dashboards || src_.dashboards() > 0;
  const std::shared_ptr<const LiveState> st = src_.run.state();
  std::shared_ptr<const std::string> message;
  {
    std::lock_guard lock(mutex_);
    idle_ = !watched;
    if (idle_) return nullptr;
    follow(*st);
    ++seq_;
    message = std::make_shared<const std::string>(dump(live_json(*st, false)));
  }
  if (src_.publish) src_.publish(message);
  return message;
}

std::shared_ptr<const std::string> Dashboard::hello() {
  const std::shared_ptr<const LiveState> st = src_.run.state();
  std::lock_guard lock(mutex_);  // what the last tick read: the next tick sends what is newer
  if (idle_) {
    // Nobody was watching, so nobody else is owed what is read now: catch up,
    // and count it as sent (this hello carries it).
    follow(*st);
    votes_sent_ = rows_.log.votes.size();
    decisions_sent_ = rows_.log.decisions.size();
    samples_sent_ = rows_.log.samples.size();
    scenario_sent_ = true;
    idle_ = false;
  }
  json aggregators = json::array();
  for (const std::string_view a : agg::aggregator_names()) aggregators.push_back(a);
  json j{{"type", "hello"},
         {"seq", seq_},
         {"mode", src_.lobby != nullptr ? "study" : "demo"},
         {"window_s", window_s},
         {"aggregators", aggregators},
         {"scenarios", sim::scenario_names(src_.config_dir)},
         {"live", live_json(*st, true)}};
  return std::make_shared<const std::string>(dump(j));
}

// ---------------------------------------------------------------- HTTP

HttpResponse Dashboard::handle(const HttpRequest& req) {
  const std::string_view route = std::string_view(req.target).substr(0, req.target.find('?'));
  if (!route.starts_with(api_prefix)) return page(req);
  // No bearer token (no header, another scheme, an empty one) is a 401 the
  // gate does not count (gate.hpp).
  const std::string_view token = Gate::bearer(req.authorization).value_or(std::string_view{});
  const double now = steady_s();
  const AdminAuth auth = gate_.check(token, req.remote, now);
  if (auth == AdminAuth::limited) {
    HttpResponse r = failure(429, "too many wrong tokens from this address: try again later");
    r.headers.emplace_back(
        "Retry-After",
        std::to_string(static_cast<int>(std::ceil(gate_.retry_after_s(req.remote, now)))));
    return r;
  }
  if (auth == AdminAuth::wrong) {
    log().warn("admin: {} {} from {}: {} token", req.method, route, req.remote,
               token.empty() ? "no" : "a wrong");
    HttpResponse r = failure(401, "the admin token is missing or wrong");
    r.headers.emplace_back("WWW-Authenticate", "Bearer");
    return r;
  }
  return api(req, route.substr(api_prefix.size()));
}

HttpResponse Dashboard::page(const HttpRequest& req) {
  if (req.method != "GET" && req.method != "HEAD") {
    HttpResponse r = failure(405, "use GET");
    r.headers.emplace_back("Allow", "GET, HEAD");
    return r;
  }
  // The page itself holds no data, but it is served only with the token in
  // the URL (the start-up line prints it); without, a login page (401).
  const std::string token = query_param(req.target, "token", 256);
  AdminAuth auth = AdminAuth::wrong;
  if (!token.empty()) auth = gate_.check(token, req.remote, steady_s());
  HttpResponse r;
  r.content_type = "text/html; charset=utf-8";
  r.headers.emplace_back("Referrer-Policy", "no-referrer");  // the token stays here
  if (auth == AdminAuth::ok) {
    r.body = read_file(src_.static_dir / "admin" / "index.html");
    if (r.body.empty()) return failure(500, "static/admin/index.html is missing");
    return r;
  }
  if (!token.empty()) log().warn("admin: /admin with a wrong token from {}", req.remote);
  r.status = auth == AdminAuth::limited ? 429 : 401;
  r.body = read_file(src_.static_dir / "admin" / "login.html");
  if (r.body.empty())
    r.body =
        "<!doctype html><title>CrowdDrone admin</title><p>Open the admin URL the server "
        "printed.</p>";
  return r;
}

HttpResponse Dashboard::api(const HttpRequest& req, std::string_view name) {
  const bool is_control = std::any_of(shapes().begin(), shapes().end(),
                                      [&](const Shape& c) { return c.action == name; });
  const bool is_read = std::find(std::begin(reads), std::end(reads), name) != std::end(reads);
  if (!is_control && !is_read) return failure(404, "no admin endpoint '" + std::string(name) + "'");
  const std::string want = is_control ? "POST" : "GET";
  if (req.method != want && !(is_read && req.method == "HEAD")) {
    HttpResponse r = failure(405, "use " + want);
    r.headers.emplace_back("Allow", is_control ? "POST" : "GET, HEAD");
    return r;
  }
  if (is_control) {
    const json body = req.body.empty() ? json::object() : json::parse(req.body, nullptr, false);
    if (!body.is_object()) return failure(400, "the body must be a JSON object");
    const std::shared_ptr<const LiveState> before = src_.run.state();  // the run it was asked in
    const double run_t = src_.run.time_s();
    Control c;
    try {
      c = control(name, body);
    } catch (const std::exception& e) {  // a run that could not begin, ...: said, and logged
      log().error("admin: {} failed: {}", name, e.what());
      c = {500, {{"ok", false}, {"error", std::string(name) + " failed: " + e.what()}}};
    }
    log_action(name, body, c, *before, run_t, req.remote);
    return json_response(c.status, c.body);
  }
  try {
    if (name == "overview") {
      HttpResponse r;
      r.content_type = "application/json";
      r.body = *hello();
      return r;
    }
    if (name == "runs") return json_response(200, catalog_.list());
    const std::optional<std::int64_t> run =
        parse_int(query_param(req.target, name == "run" ? "id" : "run", 20));
    if (!run || *run <= 0)
      return failure(400,
                     "give the run's id: ?" + std::string(name == "run" ? "id" : "run") + "=N");
    if (name == "run") {
      if (!catalog_.has(*run)) return failure(404, "no run " + std::to_string(*run));
      return json_response(200, catalog_.detail(*run));
    }
    const std::string table = query_param(req.target, "table", 32);
    HttpResponse r;
    r.content_type = "text/csv; charset=utf-8";
    r.stream = csv_export(src_.config.database, *run, table);
    r.headers.emplace_back(
        "Content-Disposition",
        "attachment; filename=\"run-" + std::to_string(*run) + "-" + table + ".csv\"");
    return r;
  } catch (const ExportError& e) {
    return failure(e.status, e.what());
  } catch (const std::exception& e) {
    log().error("admin: {}: {}", req.target, e.what());
    return failure(500, e.what());
  }
}

std::optional<std::string> Dashboard::check_scenario(const std::string& name) {
  // Only the scenarios of config/scenarios, by name: never a path.
  const std::vector<std::string> names = sim::scenario_names(src_.config_dir);
  if (std::find(names.begin(), names.end(), name) == names.end()) {
    std::string all;
    for (const std::string& n : names) all += (all.empty() ? "" : ", ") + n;
    return "no scenario '" + name + "' (one of " + all + ")";
  }
  try {
    src_.scenario(name);
  } catch (const std::exception& e) {
    return "scenario '" + name + "' cannot be loaded: " + e.what();
  }
  return std::nullopt;
}

std::optional<std::string> Dashboard::check_plan_run(const json& run, study::PlanRun& out) {
  if (!run.is_object()) return "each run is an object {scenario, aggregator, duration_s}";
  for (const auto& [key, value] : run.items())
    if (key != "scenario" && key != "aggregator" && key != "duration_s")
      return "unknown field '" + key + "' in a run (scenario, aggregator, duration_s)";
  const std::optional<std::string> scenario = text_field(run, "scenario");
  const std::optional<std::string> aggregator = text_field(run, "aggregator");
  const auto duration = run.find("duration_s");
  if (!scenario || !aggregator || duration == run.end() || !duration->is_number())
    return "each run needs scenario, aggregator (strings) and duration_s (a number)";
  const double d = duration->get<double>();
  if (!(d > 0 && d <= 86400)) return "duration_s must be in (0, 86400]";
  if (auto e = check_aggregator(*aggregator)) return e;
  if (auto e = check_scenario(*scenario)) return e;
  out = {*scenario, *aggregator, d};
  return std::nullopt;
}

Dashboard::Control Dashboard::control(std::string_view action, const json& body) {
  const double now = study::unix_now();
  study::Lobby* lobby = src_.lobby;
  const std::shared_ptr<const LiveState> st = src_.run.state();
  const auto ok = [](json extra = json::object()) {
    extra["ok"] = true;
    return Control{200, std::move(extra)};
  };
  const auto refuse = [](int status, std::string error) {
    return Control{status, {{"ok", false}, {"error", std::move(error)}}};
  };
  if (auto e = check_shape(action, body)) return refuse(400, *e);
  if (action == "call") {
    if (lobby == nullptr) return refuse(409, "the demo has no lobby: everyone flies at once");
    const int called = lobby->call(now);
    return called > 0 ? ok({{"called", called}})
                      : refuse(409, "nobody is waiting, or a flight is already on");
  }
  if (action == "start" || action == "next") {
    if (lobby != nullptr) {
      if (action == "start")
        return lobby->start_now(now) ? ok() : refuse(409, "no call is on: call the lobby first");
      return lobby->next_run(now) ? ok({{"run", src_.run.run_id()}})
                                  : refuse(409, "no flight is on");
    }
    // The demo: a new run (of this scenario and aggregator unless named).
    std::string scenario = st->scenario->name, aggregator = st->aggregator;
    if (auto s = text_field(body, "scenario")) scenario = *s;
    if (auto a = text_field(body, "aggregator")) aggregator = *a;
    if (auto e = check_aggregator(aggregator)) return refuse(400, *e);
    if (auto e = check_scenario(scenario)) return refuse(400, *e);
    return ok({{"run", src_.run.begin(src_.scenario(scenario), aggregator, "restarted")}});
  }
  if (action == "end") {
    if (lobby != nullptr)
      return lobby->end_flight(now, body.value("release_lobby", false))
                 ? ok()
                 : refuse(409, "no flight is on");
    if (!st->active) return refuse(409, "no run is on");
    src_.run.end("ended");
    return ok();
  }
  if (action == "aggregator") {
    const std::optional<std::string> name = text_field(body, "name");
    if (!name) return refuse(400, "give the aggregator's name");
    if (auto e = check_aggregator(*name)) return refuse(400, *e);
    if (lobby != nullptr) {
      const std::int64_t run = lobby->switch_aggregator(*name, now);
      return ok({{"run", run > 0 ? json(run) : json(nullptr)}, {"next_flight", run == 0}});
    }
    return ok({{"run", src_.run.begin(*st->scenario, *name, "switched")}});
  }
  if (action == "hold") {
    if (!body.contains("on")) return refuse(400, "on must be true or false");
    const bool on = body["on"].get<bool>();
    src_.run.hold(on);
    return ok({{"held", on}});
  }
  if (action == "kick" || action == "ban") {
    const std::optional<std::string> reason = text_field(body, "reason");
    if (!reason || reason->empty() || reason->size() > 200)
      return refuse(400, "give a reason (1 to 200 characters)");
    if (action == "ban") {
      const std::optional<std::string> worker = text_field(body, "worker");
      if (!worker || worker->empty() || worker->size() > 64)
        return refuse(400, "worker must be a workerId");
      if (lobby != nullptr)
        lobby->ban(*worker, *reason, now);
      else if (src_.ban_name)
        src_.ban_name(*worker);
      return ok({{"worker", *worker}});
    }
    std::optional<std::string> assignment = text_field(body, "assignment");
    std::optional<agg::MemberId> member;
    if (body.contains("member")) {
      const json& m = body["member"];
      if (!m.is_number_unsigned() || m.get<std::uint64_t>() > UINT32_MAX)
        return refuse(400, "member must be a member id (0 to 4294967295)");
      member = m.get<agg::MemberId>();
    }
    if (!assignment && !member) return refuse(400, "give member (a number) or assignment");
    if (member && *member < static_cast<agg::MemberId>(bots_))
      return refuse(409, "a simulated member cannot be kicked");
    if (lobby != nullptr) {
      if (!assignment)
        for (const study::Lobby::AssignmentView& a : lobby->assignments(now))
          if (a.member == *member && !study::is_terminal(a.phase)) assignment = a.assignment;
      if (!assignment || !lobby->kick(*assignment, *reason, now))
        return refuse(404, "no such worker in the study (or already gone)");
      return ok({{"assignment", *assignment}});
    }
    if (!member || !src_.kick_member) return refuse(400, "give member (a number)");
    const int closed = src_.kick_member(*member, "You have been removed: " + *reason);
    return closed > 0 ? ok({{"closed", closed}}) : refuse(404, "no such member is connected");
  }
  // plan
  if (lobby == nullptr) return refuse(409, "the demo has no plan");
  const auto runs = body.find("runs");
  if (runs == body.end() || runs->size() > 100)
    return refuse(400, "runs must be a list of at most 100 runs");
  std::vector<study::PlanRun> rest;
  for (const json& r : *runs) {
    study::PlanRun p;
    if (auto e = check_plan_run(r, p)) return refuse(400, *e);
    rest.push_back(std::move(p));
  }
  if (!lobby->set_plan(rest)) return refuse(409, "the plan cannot be empty between flights");
  return ok({{"runs", rest.size()}});
}

void Dashboard::log_action(std::string_view action, const json& asked, const Control& answer,
                           const LiveState& st, double run_t, const std::string& address) {
  const json data{{"asked", asked}, {"answer", answer.body}};
  const std::int64_t run = st.active ? st.run : 0;
  src_.store.append(
      rows::AdminAction{study::unix_now(), std::string(action), run, run_t, dump(data), address});
  if (run > 0)
    src_.store.append(rows::Event{run, run_t, "admin_" + std::string(action), 0, dump(data)});
  if (answer.status == 200)
    log().info("admin: {} {} from {}", action, dump(asked), address);
  else
    log().info("admin: {} refused ({}) from {}", action, answer.body.value("error", ""), address);
}

}  // namespace crowddrone::server::admin
