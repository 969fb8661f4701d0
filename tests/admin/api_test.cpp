// The dashboard's API without sockets: the real Dashboard over a real
// LiveRun (its control loop and in-process bots), a real Store file and, for
// the study, a real Lobby; the listener's part is stood in for by functions
// that record what they were asked. Requests go straight to handle().
#include <catch2/catch.hpp>
#include <chrono>
#include <deque>
#include <nlohmann/json.hpp>
#include <set>
#include <thread>

#include "server/admin/dashboard.hpp"
#include "server/admin/export.hpp"
#include "server/admin/gate.hpp"
#include "tests/store/helpers.hpp"
#include "tests/support/csv.hpp"
#include "tests/support/eventually.hpp"

using namespace crowddrone;
using namespace crowddrone::server;
using namespace std::chrono_literals;
using nlohmann::json;
namespace fs = std::filesystem;

namespace {

const std::string token = "admin-test-token-0123456789";

// Flies the lobby's runs on the LiveRun (as serve does).
struct Flights final : study::RunControl {
  LiveRun& run;
  std::function<const sim::Scenario&(const std::string&)> scenario;
  Flights(LiveRun& r, std::function<const sim::Scenario&(const std::string&)> s)
      : run(r), scenario(std::move(s)) {}
  std::int64_t begin(const study::PlanRun& r, rows::RunOutcome ending) override {
    return run.begin(scenario(r.scenario), r.aggregator, ending);
  }
  void end(rows::RunOutcome outcome) override { run.end(outcome); }
  double elapsed_s() const override { return run.time_s(); }
  bool finished() const override { return run.finished(); }
  agg::MemberId member_of(const std::string& w) override { return run.member_of(w); }
};

struct Server {
  fs::path dir, db;
  Config config;
  std::deque<sim::Scenario> scenarios;
  std::unique_ptr<Store> store;
  std::unique_ptr<LiveRun> run;
  std::unique_ptr<Flights> flights;
  std::unique_ptr<study::Lobby> lobby;
  std::unique_ptr<admin::Dashboard> dash;
  std::vector<std::pair<agg::MemberId, std::string>> kicked;
  std::vector<std::string> banned;
  int published = 0;
  std::vector<WorkerInfo> workers;
  std::optional<mturk::Recruiter::Stats> recruiting;  // what the recruiting loop reports
  std::size_t dashboards = 1;                         // connected to /ws/admin

  explicit Server(const std::string& name, bool study = false,
                  admin::Gate::Limits limits = admin::Gate::Limits{},
                  admin::Keep keep = admin::Keep{}) {
    db = test::fresh("admin-" + name);
    dir = db.parent_path();
    config.database = db.string();
    config.run.bots = "optimal:2";
    config.run.aggregator = "borda";
    config.study.plan = {{"figure-of-eight", "borda", 600}, {"figure-of-eight", "mob", 600}};
    store = std::make_unique<Store>(db);
    run = std::make_unique<LiveRun>(config, scenario("figure-of-eight"), store.get(), !study);
    admin::Sources s(config, *run, *store);
    if (study) {
      flights = std::make_unique<Flights>(
          *run, [this](const std::string& n) -> const sim::Scenario& { return scenario(n); });
      lobby = std::make_unique<study::Lobby>(config.study, "secret-secret-secret", store.get(),
                                             *flights, 2);
      s.lobby = lobby.get();
    }
    s.workers = [this] { return workers; };
    s.kick_member = [this](agg::MemberId m, const std::string& why) {
      kicked.emplace_back(m, why);
      return m == 7 ? 1 : 0;  // member 7 is "connected"
    };
    s.ban_name = [this](const std::string& n) { banned.push_back(n); };
    s.publish = [this](std::shared_ptr<const std::string>) { ++published; };
    s.viewers = [] { return std::size_t{3}; };
    s.recruit = [this] { return recruiting; };
    s.dashboards = [this] { return dashboards; };
    s.scenario = [this](const std::string& n) -> const sim::Scenario& { return scenario(n); };
    s.static_dir = fs::path(CROWDDRONE_SOURCE_DIR) / "static";
    s.config_dir = fs::path(CROWDDRONE_SOURCE_DIR) / "config";
    dash = std::make_unique<admin::Dashboard>(std::move(s), token, limits, keep);
  }
  ~Server() {
    dash.reset();
    run->stop();
  }
  const sim::Scenario& scenario(const std::string& name) {
    for (const sim::Scenario& s : scenarios)
      if (s.name == name) return s;
    return scenarios.emplace_back(
        sim::find_scenario(name, fs::path(CROWDDRONE_SOURCE_DIR) / "config"));
  }

  HttpResponse call(const std::string& method, const std::string& target,
                    const std::string& bearer = token, const std::string& body = "",
                    const std::string& from = "10.0.0.1") {
    HttpRequest r;
    r.method = method;
    r.target = target;
    if (!bearer.empty()) r.authorization = "Bearer " + bearer;
    r.body = body;
    r.remote = from;
    return dash->handle(r);
  }
  json post(const std::string& action, const json& body, int expect = 200) {
    const HttpResponse r = call("POST", "/api/admin/" + action, token, body.dump());
    INFO(action << " " << body.dump() << " -> " << r.status << " " << r.body);
    CHECK(r.status == expect);
    return json::parse(r.body);
  }
  // Waits until the control loop has taken what was asked.
  template <class F>
  bool until(F&& done, std::chrono::milliseconds limit = 3000ms) {
    return crowddrone::test::eventually(std::forward<F>(done), limit, 20ms);
  }
  double count(const std::string& sql) {
    store->flush();
    return test::scalar(db, sql);
  }
};

std::string header(const HttpResponse& r, const std::string& name) {
  for (const auto& [k, v] : r.headers)
    if (k == name) return v;
  return {};
}

std::string drain(const HttpResponse& r) {
  std::string all, chunk;
  for (bool more = true; more;) {
    chunk.clear();
    more = r.stream(chunk);
    all += chunk;
  }
  return all;
}

std::size_t lines(const std::string& csv) {
  std::size_t n = 0;
  for (std::size_t at = csv.find("\r\n"); at != std::string::npos; at = csv.find("\r\n", at + 2))
    ++n;
  return n;
}

}  // namespace

TEST_CASE("the gate: constant-time token, failures per address, a bounded table", "[admin]") {
  admin::Gate gate("s3cret-token", {3, 60, 4});
  CHECK(gate.check("s3cret-token", "a", 0) == AdminAuth::ok);
  CHECK(gate.check("s3cret-toke", "a", 1) == AdminAuth::wrong);  // a prefix
  CHECK(gate.check("s3cret-tokenX", "a", 2) == AdminAuth::wrong);
  CHECK(gate.check("", "a", 3) == AdminAuth::wrong);  // no token: refused, not counted
  CHECK(gate.check("s3cret-token", "a", 3) == AdminAuth::ok);
  CHECK(gate.check("guess", "a", 3) == AdminAuth::wrong);
  // Three failures within the window: refused without looking, right token or not.
  CHECK(gate.check("s3cret-token", "a", 4) == AdminAuth::limited);
  CHECK(gate.retry_after_s("a", 4) == Approx(57));  // the window began at the first failure
  CHECK(gate.check("s3cret-token", "b", 4) == AdminAuth::ok);   // another address
  CHECK(gate.check("s3cret-token", "a", 61) == AdminAuth::ok);  // the window passed
  CHECK(gate.failures() == 3);
  // The table is bounded: past max_addresses the oldest entry goes (and its count).
  for (int i = 0; i < 3; ++i) gate.check("x", "c", 100);
  CHECK(gate.check("s3cret-token", "c", 101) == AdminAuth::limited);
  for (const char* other : {"d", "e", "f", "g"}) gate.check("x", other, 102);
  CHECK(gate.check("s3cret-token", "c", 103) == AdminAuth::ok);
  CHECK(admin::Gate::bearer("Bearer abc") == "abc");
  CHECK_FALSE(admin::Gate::bearer("bearer abc"));
  CHECK_FALSE(admin::Gate::bearer("Basic abc"));
  CHECK_THROWS(admin::Gate("", {}));
  // One IPv6 client holds a /64: its addresses share one count.
  admin::Gate six("s3cret-token", {2, 60, 4});
  CHECK(six.check("x", "2001:db8:1:2::1", 0) == AdminAuth::wrong);
  CHECK(six.check("x", "2001:db8:1:2::2", 0) == AdminAuth::wrong);
  CHECK(six.check("s3cret-token", "2001:db8:1:2::3", 1) == AdminAuth::limited);
  CHECK(six.retry_after_s("2001:db8:1:2::99", 1) > 0);
  CHECK(six.check("s3cret-token", "2001:db8:1:3::1", 1) == AdminAuth::ok);  // another /64
}

TEST_CASE("every admin route needs the token, and wrong ones are limited per address", "[admin]") {
  Server s("auth");
  const std::vector<std::pair<std::string, std::string>> routes = {
      {"GET", "/api/admin/overview"},    {"GET", "/api/admin/runs"},
      {"GET", "/api/admin/run?id=1"},    {"GET", "/api/admin/export?run=1&table=votes"},
      {"POST", "/api/admin/call"},       {"POST", "/api/admin/start"},
      {"POST", "/api/admin/next"},       {"POST", "/api/admin/end"},
      {"POST", "/api/admin/aggregator"}, {"POST", "/api/admin/hold"},
      {"POST", "/api/admin/kick"},       {"POST", "/api/admin/ban"},
      {"POST", "/api/admin/plan"},       {"GET", "/api/admin/nothing"}};
  // Bodies that would do something with the token.
  const std::map<std::string, std::string> bodies = {
      {"/api/admin/start", R"({"aggregator":"mob"})"},
      {"/api/admin/end", "{}"},
      {"/api/admin/aggregator", R"({"name":"mob"})"},
      {"/api/admin/hold", R"({"on":true})"},
      {"/api/admin/kick", R"({"member":7,"reason":"x"})"},
      {"/api/admin/ban", R"({"worker":"W9","reason":"x"})"}};
  const auto body_of = [&](const std::string& target) {
    const auto b = bodies.find(target);
    return b == bodies.end() ? std::string("{}") : b->second;
  };
  REQUIRE(s.until([&] { return s.run->state()->active; }));
  const std::int64_t run = s.run->run_id();
  int from = 0;
  for (const auto& [method, target] : routes) {
    INFO(method << " " << target);
    // Each from its own address, so that the limit does not step in here.
    const std::string address = "10.1.0." + std::to_string(++from);
    const HttpResponse none = s.call(method, target, "", body_of(target), address);
    CHECK(none.status == 401);
    CHECK(header(none, "WWW-Authenticate") == "Bearer");
    CHECK(s.call(method, target, token + "x", body_of(target), address).status == 401);
    CHECK(s.call(method, target, token.substr(1), body_of(target), address).status == 401);
  }
  CHECK(s.dash->auth_failures() == 2 * routes.size());  // not those without a token
  // Nothing a refused request asked was done, nor logged.
  CHECK_FALSE(s.run->held());
  CHECK(s.run->run_id() == run);
  CHECK(s.run->state()->active);
  CHECK(s.kicked.empty());
  CHECK(s.banned.empty());
  CHECK(s.count("SELECT COUNT(*) FROM admin_actions") == 0);
  from = 0;
  for (const auto& [method, target] : routes) {  // with the token, each is answered
    INFO(method << " " << target);
    CHECK(
        s.call(method, target, token, body_of(target), "10.1.0." + std::to_string(++from)).status !=
        401);
  }
  // Ten failures from one address: 429 with Retry-After, even with the token.
  for (int i = 0; i < 10; ++i)
    CHECK(s.call("GET", "/api/admin/runs", "guess", "", "10.9.9.9").status == 401);
  const HttpResponse limited = s.call("GET", "/api/admin/runs", token, "", "10.9.9.9");
  CHECK(limited.status == 429);
  CHECK(std::stoi(header(limited, "Retry-After")) > 0);
  CHECK(s.call("GET", "/api/admin/runs", token, "", "10.9.9.8").status == 200);

  // The page: only with the token in the URL; a login page (401) without.
  const HttpResponse page = s.call("GET", "/admin?token=" + token, "");
  CHECK(page.status == 200);
  CHECK(page.content_type == "text/html; charset=utf-8");
  CHECK(page.body.find("admin.js") != std::string::npos);
  const HttpResponse login = s.call("GET", "/admin", "");
  CHECK(login.status == 401);
  CHECK(login.body.find("token") != std::string::npos);
  CHECK(s.call("GET", "/admin?token=nope", "").status == 401);
  CHECK(s.call("POST", "/admin?token=" + token, "").status == 405);
}

TEST_CASE("no token is a 401 but no failure: twenty do not lock the admin's address out",
          "[admin]") {
  Server s("no-token");
  const std::string from = "10.7.7.7";
  // What any page the admin's browser visits can send: no Authorization
  // header, another scheme, an empty bearer token, /admin without one, and
  // (a page of the same origin) the socket's auth message with an empty token.
  for (int i = 0; i < 20; ++i) {
    INFO("round " << i);
    CHECK(s.call("GET", "/api/admin/runs", "", "", from).status == 401);
    HttpRequest other;
    other.method = "GET";
    other.target = "/api/admin/runs";
    other.authorization = i % 2 == 0 ? "Bearer " : "Basic YWRtaW46YWRtaW4=";
    other.remote = from;
    CHECK(s.dash->handle(other).status == 401);
    CHECK(s.call("GET", "/admin", "", "", from).status == 401);
    CHECK(s.dash->authorize("", from) == AdminAuth::wrong);
  }
  CHECK(s.dash->auth_failures() == 0);
  CHECK(s.call("GET", "/api/admin/runs", token, "", from).status == 200);
  CHECK(s.call("GET", "/admin?token=" + token, "", "", from).status == 200);
  CHECK(s.dash->authorize(token, from) == AdminAuth::ok);
  // Wrong tokens still lock it out: ten, then 429 with the right one too.
  for (int i = 0; i < 10; ++i)
    CHECK(s.call("GET", "/api/admin/runs", "guess-" + std::to_string(i), "", from).status == 401);
  const HttpResponse limited = s.call("GET", "/api/admin/runs", token, "", from);
  CHECK(limited.status == 429);
  CHECK(std::stoi(header(limited, "Retry-After")) > 0);
  CHECK(s.dash->authorize(token, from) == AdminAuth::limited);
  CHECK(s.dash->auth_failures() == 10);
  // Meanwhile, no token from there is still a 401, and still not counted.
  CHECK(s.call("GET", "/api/admin/runs", "", "", from).status == 401);
  CHECK(s.dash->auth_failures() == 10);
}

TEST_CASE("demo controls: hold, switch, end, start, kick, ban, each logged", "[admin]") {
  Server s("demo");
  const std::int64_t first = s.run->run_id();
  REQUIRE(first > 0);
  REQUIRE(s.until([&] { return s.run->state()->active; }));  // the loop has started it
  CHECK(s.post("hold", {{"on", true}})["held"] == true);
  CHECK(s.run->held());
  CHECK(s.until([&] { return s.run->state()->held; }));
  s.post("hold", {{"on", "yes"}}, 400);
  CHECK(s.post("hold", {{"on", false}})["held"] == false);
  CHECK_FALSE(s.run->held());

  // The switch ends the run and starts the next with the same crowd.
  const json sw = s.post("aggregator", {{"name", "mob"}});
  const std::int64_t second = sw["run"].get<std::int64_t>();
  CHECK(second == first + 1);
  CHECK(s.until([&] { return s.run->state()->run == second; }));
  CHECK(s.run->state()->aggregator == "mob");
  CHECK(s.post("aggregator", {{"name", "copeland"}}, 400)["error"].get<std::string>().find(
            "borda") != std::string::npos);
  CHECK(s.count("SELECT COUNT(*) FROM runs WHERE id = " + std::to_string(first) +
                " AND outcome = 'switched'") == 1);

  s.post("end", json::object());
  CHECK(s.until([&] { return !s.run->state()->active; }));
  s.post("end", json::object(), 409);
  const json started = s.post("start", {{"aggregator", "majority"}});
  CHECK(s.until([&] { return s.run->state()->run == started["run"] && s.run->state()->active; }));
  CHECK(s.run->state()->aggregator == "majority");
  s.post("start", {{"scenario", "no-such-place"}}, 400);

  // Kicks need a reason; a bot cannot be kicked; ban.
  s.post("kick", {{"member", 7}}, 400);
  s.post("kick", {{"member", 7}, {"reason", std::string(201, 'x')}}, 400);
  s.post("kick", {{"member", 0}, {"reason", "bots fly on"}}, 409);
  CHECK(s.post("kick", {{"member", 7}, {"reason", "trolling"}})["closed"] == 1);
  REQUIRE(s.kicked.size() == 1);
  CHECK(s.kicked[0].first == 7);
  CHECK(s.kicked[0].second.find("trolling") != std::string::npos);
  s.post("kick", {{"member", 8}, {"reason", "gone"}}, 404);
  s.post("ban", {{"worker", "W9"}, {"reason", "spam"}});
  CHECK(s.banned == std::vector<std::string>{"W9"});
  s.post("call", json::object(), 409);  // the demo has no lobby
  s.post("plan", {{"runs", json::array()}}, 409);

  // A misspelt or mistyped field is refused, never ignored; a scenario is a
  // name from config/scenarios, never a path; member ids are 32-bit.
  CHECK(s.post("end", {{"release_loby", true}}, 400)["error"].get<std::string>().find(
            "release_lobby") != std::string::npos);
  s.post("hold", {{"on", 1}}, 400);
  s.post("start", {{"scenario", 5}}, 400);
  s.post("start", {{"scenario", "../config/scenarios/figure-of-eight"}}, 400);
  s.post("start", {{"scenario", "/etc/hostname"}}, 400);
  s.post("kick", {{"member", 4294967296LL}, {"reason", "overflow"}}, 400);
  s.post("kick", {{"member", -1}, {"reason", "negative"}}, 400);
  s.post("kick", {{"assignment", 7}, {"reason", "typed"}}, 400);
  CHECK(s.kicked.size() == 2);  // members 7 and 8 above; none of these reached the listener

  // Wrong method, wrong body, unknown action.
  CHECK(s.call("GET", "/api/admin/hold").status == 405);
  CHECK(s.call("POST", "/api/admin/runs").status == 405);
  CHECK(s.call("POST", "/api/admin/hold", token, "[1,2").status == 400);
  CHECK(s.call("POST", "/api/admin/hold", token, "[true]").status == 400);
  CHECK(s.call("POST", "/api/admin/fly").status == 404);

  // Every control that got past the token is in admin_actions, with what it
  // did; those during a run are also events of that run.
  CHECK(s.count("SELECT COUNT(*) FROM admin_actions") == 25);
  CHECK(s.count("SELECT COUNT(*) FROM admin_actions WHERE action = 'kick' AND "
                "json_extract(data, '$.answer.ok') = 1 AND address = '10.0.0.1'") == 1);
  CHECK(s.count("SELECT COUNT(*) FROM admin_actions WHERE action = 'aggregator' AND run = " +
                std::to_string(first)) == 1);
  CHECK(s.count("SELECT COUNT(*) FROM events WHERE kind = 'admin_hold' AND run = " +
                std::to_string(first)) == 3);
}

TEST_CASE("the live view: the crowd, the log's votes once each, the hello", "[admin]") {
  Server s("live");
  s.workers = {{true, 7, "W1", "", 12.5, 1.25}, {false, 9, "W2", "", 1, -1}};
  std::vector<json> deltas;
  std::set<std::tuple<double, agg::MemberId, std::string>> seen;
  std::size_t votes = 0;
  for (int i = 0; i < 12; ++i) {
    std::this_thread::sleep_for(250ms);
    deltas.push_back(json::parse(*s.dash->tick()));
    for (const json& v : deltas.back()["votes"]) {
      ++votes;
      seen.insert({v[0].get<double>(), v[1].get<agg::MemberId>(), v[2].get<std::string>()});
    }
  }
  CHECK(s.published == 12);
  const json& last = deltas.back();
  CHECK(last["type"] == "live");
  CHECK(last["seq"] == 12);
  CHECK(deltas.front().contains("scenario"));  // the first of a run carries its geometry
  CHECK_FALSE(last.contains("scenario"));
  CHECK(last["run"]["aggregator"] == "borda");
  CHECK(last["run"]["active"] == true);
  CHECK(last["run"]["progress"]["rings"] == s.scenario("figure-of-eight").path.size());
  CHECK(last["run"]["metrics"].contains("input_rate_per_min"));
  CHECK(last["run"]["metrics"]["input_rate_per_min"].get<double>() > 0);
  // Two bots and the one joined worker; the other socket holds no member.
  REQUIRE(last["crowd"].size() == 3);
  CHECK(last["crowd"][0]["name"] == "W1");
  CHECK(last["crowd"][0]["latency_ms"] == 1.25);
  CHECK(last["crowd"][1]["kind"] == "bot");
  CHECK(last["crowd"][1]["votes_per_min"].get<double>() > 0);
  CHECK(last["crowd"][1]["last_vote"].is_object());
  CHECK(last["health"]["viewers"] == 3);
  CHECK(last["lobby"].is_null());
  CHECK(last["recruit"].is_null());  // not recruiting
  // Each logged vote reached the dashboards once: no repeats across messages,
  // and all of them (what the log had at the last read).
  CHECK(votes == seen.size());
  const double logged = s.count("SELECT COUNT(*) FROM votes WHERE accepted AND run = " +
                                std::to_string(s.run->run_id()));
  CHECK(votes > 0);
  CHECK(static_cast<double>(votes) <= logged);
  // The hello: the same sequence number as the last message, the window so far.
  const json hello = json::parse(*s.dash->hello());
  CHECK(hello["type"] == "hello");
  CHECK(hello["seq"] == 12);
  CHECK(hello["mode"] == "demo");
  CHECK(hello["aggregators"].size() == agg::aggregator_names().size());
  CHECK(hello["live"]["scenario"]["rings"].size() == s.scenario("figure-of-eight").rings.size());
  CHECK(hello["live"]["votes"].size() == votes);  // all within the 60 s window
  CHECK(hello["live"]["trail"].size() > 0);
  CHECK(hello["live"]["leaders"].is_array());  // Borda names no leader: one change, to null
  REQUIRE(hello["live"]["leaders"].size() == 1);
  CHECK(hello["live"]["leaders"][0][1].is_null());
  // With the recruiting loop: its figures against the target and the budget.
  mturk::Recruiter::Stats r;
  r.hits_open = 2;
  r.assignments_posted = 9;
  r.committed_usd = 5.4;
  s.recruiting = r;
  const json with_recruit = json::parse(*s.dash->tick());
  for (const json& v : with_recruit["votes"]) {
    ++votes;
    seen.insert({v[0].get<double>(), v[1].get<agg::MemberId>(), v[2].get<std::string>()});
  }
  const json& recruiting = with_recruit["recruit"];
  CHECK(recruiting["hits_open"] == 2);
  CHECK(recruiting["assignments_posted"] == 9);
  CHECK(recruiting["committed_usd"] == 5.4);
  CHECK(recruiting["budget_usd"] == s.config.mturk.budget_usd);
  const std::int64_t run_id = s.run->run_id();
  // Once the run has ended and its last rows are committed, every vote has
  // been sent, once.
  s.post("end", json::object());
  REQUIRE(s.until([&] { return !s.run->state()->active; }));
  REQUIRE(s.store->flush());  // every row the run appended is committed
  std::size_t after = votes;
  for (int i = 0; i < 2; ++i) {
    const json m = json::parse(*s.dash->tick());  // kept: the loop reads into it
    for (const json& v : m["votes"]) {
      ++after;
      seen.insert({v[0].get<double>(), v[1].get<agg::MemberId>(), v[2].get<std::string>()});
    }
  }
  CHECK(after == seen.size());
  CHECK(static_cast<double>(after) ==
        s.count("SELECT COUNT(*) FROM votes WHERE accepted AND run = " + std::to_string(run_id)));
}

TEST_CASE("a workerId that is not UTF-8 cannot stop the live view", "[admin]") {
  Server s("utf8");
  s.workers = {{true, 7, "W\xff", "", 3, 2}};
  std::string m;
  REQUIRE_NOTHROW(m = *s.dash->tick());
  CHECK(m.find("W\xEF\xBF\xBD") != std::string::npos);  // U+FFFD in its place
  REQUIRE_NOTHROW(m = *s.dash->hello());
  CHECK(json::parse(m)["type"] == "hello");
  // A body that is not UTF-8 is not JSON: refused, and nothing else happens.
  CHECK(s.call("POST", "/api/admin/kick", token, "{\"member\":7,\"reason\":\"\xff\"}").status ==
        400);
  CHECK(s.kicked.empty());
}

TEST_CASE("nobody watching: nothing read or sent, and the first hello catches up, once",
          "[admin]") {
  Server s("idle");
  s.dashboards = 0;
  for (int i = 0; i < 6; ++i) {
    std::this_thread::sleep_for(250ms);
    CHECK(s.dash->tick() == nullptr);
  }
  CHECK(s.published == 0);
  const json hello = json::parse(*s.dash->hello());  // a dashboard connects
  s.dashboards = 1;
  const std::size_t caught_up = hello["live"]["votes"].size();
  CHECK(caught_up > 0);
  std::set<std::pair<double, agg::MemberId>> seen;
  for (const json& v : hello["live"]["votes"])
    seen.insert({v[0].get<double>(), v[1].get<agg::MemberId>()});
  std::this_thread::sleep_for(500ms);
  const json next = json::parse(*s.dash->tick());
  CHECK(s.published == 1);
  for (const json& v : next["votes"]) {
    INFO(v.dump());
    CHECK_FALSE(seen.contains({v[0].get<double>(), v[1].get<agg::MemberId>()}));  // not twice
  }
}

TEST_CASE("a run longer than the dashboard keeps: bounded rows, the window kept, no metrics",
          "[admin]") {
  Server s("keep", false, {}, {20, 40});  // at most 20 votes and 40 samples
  std::size_t most_votes = 0, most_trail = 0, votes = 0;
  json last;
  for (int i = 0; i < 12; ++i) {
    std::this_thread::sleep_for(250ms);
    last = json::parse(*s.dash->tick());
    votes += last["votes"].size();
    const json hello = json::parse(*s.dash->hello());
    most_votes = std::max(most_votes, hello["live"]["votes"].size());
    most_trail = std::max(most_trail, hello["live"]["trail"].size());
  }
  // 3 s of 2 bots at 50 Hz: 150 samples, so the cap was passed.
  CHECK(most_trail <= 40 / admin::Dashboard::trail_stride + 1);
  CHECK(most_votes <= 20);
  CHECK(votes > 0);  // the newest still reach the dashboards
  CHECK(last["run"]["metrics_note"].is_string());
}

TEST_CASE("runs, one run's report and CSV export of a finished run", "[admin]") {
  Server s("runs");
  REQUIRE(s.until([&] { return s.run->time_s() >= 1.5; }, 20s));  // a run with rows to export
  const std::int64_t id = s.run->run_id();
  s.post("end", json::object());
  REQUIRE(s.until([&] { return !s.run->state()->active; }));
  const double votes = s.count("SELECT COUNT(*) FROM votes WHERE run = " + std::to_string(id));
  REQUIRE(votes > 0);

  const HttpResponse list = s.call("GET", "/api/admin/runs");
  REQUIRE(list.status == 200);
  const json runs = json::parse(list.body);
  REQUIRE(runs["runs"].size() == 1);
  CHECK(runs["runs"][0]["id"] == id);
  CHECK(runs["runs"][0]["outcome"] == "ended");
  CHECK(runs["runs"][0]["votes"].get<double>() ==
        s.count("SELECT COUNT(*) FROM votes WHERE accepted AND run = " + std::to_string(id)));
  CHECK(runs["metrics"].size() == 6);
  CHECK(runs["summary"].size() > 0);

  const HttpResponse one = s.call("GET", "/api/admin/run?id=" + std::to_string(id));
  REQUIRE(one.status == 200);
  const json report = json::parse(one.body);
  CHECK(report["trajectory"].size() > 10);
  CHECK(report["trajectory"].size() <= 2000);
  CHECK(report["members"].size() == 2);
  CHECK(report["leaders"].is_array());
  CHECK(report["figure4"]["t1"].get<double>() > report["figure4"]["t0"].get<double>());
  CHECK(s.call("GET", "/api/admin/run?id=99").status == 404);
  CHECK(s.call("GET", "/api/admin/run?id=x").status == 400);

  const HttpResponse csv =
      s.call("GET", "/api/admin/export?run=" + std::to_string(id) + "&table=votes");
  REQUIRE(csv.status == 200);
  REQUIRE(csv.stream);
  CHECK(csv.content_type == "text/csv; charset=utf-8");
  CHECK(header(csv, "Content-Disposition") ==
        "attachment; filename=\"run-" + std::to_string(id) + "-votes.csv\"");
  const std::string body = drain(csv);
  CHECK(body.rfind("t,worker,action,accepted,reason\r\n", 0) == 0);
  CHECK(static_cast<double>(lines(body) - 1) == votes);
  for (const std::string_view table : admin::export_tables()) {
    const HttpResponse r = s.call(
        "GET", "/api/admin/export?run=" + std::to_string(id) + "&table=" + std::string(table));
    REQUIRE(r.stream);
    const std::string all = drain(r);
    INFO(table);
    CHECK(static_cast<double>(lines(all) - 1) ==
          s.count("SELECT COUNT(*) FROM " + std::string(table) +
                  " WHERE run = " + std::to_string(id)));
  }
  CHECK(s.call("GET", "/api/admin/export?run=" + std::to_string(id) + "&table=runs").status == 400);
  CHECK(s.call("GET", "/api/admin/export?run=99&table=votes").status == 404);
  CHECK(s.call("GET", "/api/admin/export?table=votes").status == 400);
}

TEST_CASE("CSV fields are quoted when they must be", "[admin]") {
  std::string out;
  admin::append_csv_field(out, "plain");
  out += ',';
  admin::append_csv_field(out, R"({"a":1,"b":"x"})");
  out += ',';
  admin::append_csv_field(out, "two\nlines");
  CHECK(out == R"(plain,"{""a"":1,""b"":""x""}","two)"
               "\nlines\"");
}

TEST_CASE("CSV cells: text that a spreadsheet would run is neutralised, numbers stay numbers",
          "[admin]") {
  const auto field = [](const admin::CsvCell& cell) {
    std::string out;
    admin::append_csv_field(out, cell);
    return out;
  };
  // Text beginning with = + - @, tab or CR gets a ' (inside the quotes when quoted).
  CHECK(field("=1+1") == "'=1+1");
  CHECK(field("+SUM(1,1)") == "\"'+SUM(1,1)\"");
  CHECK(field("@cmd") == "'@cmd");
  CHECK(field("-2") == "'-2");  // text, whatever it looks like: the cell's type decides
  CHECK(field("\tx") == "'\tx");
  CHECK(field("\r=1") == "\"'\r=1\"");
  CHECK(field(R"(=HYPERLINK("http://x","y"))") == R"csv("'=HYPERLINK(""http://x"",""y"")")csv");
  // Only the first character counts; quoting as before.
  CHECK(field("a=b") == "a=b");
  CHECK(field("x,-1") == "\"x,-1\"");
  CHECK(field("") == "");
  // Numbers as written, negative ones too; NULL is empty.
  CHECK(field(std::int64_t{-3}) == "-3");
  CHECK(field(-1.5) == "-1.5");
  CHECK(field(-0.495) == "-0.495");
  CHECK(field(2.0) == "2");
  CHECK(field(std::monostate{}) == "");
}

TEST_CASE("the workers CSV of a run: names that are formulas come out as text", "[admin]") {
  Server s("csv-formula");
  REQUIRE(s.until([&] { return s.run->state()->active; }));
  const std::int64_t run = s.run->run_id();
  const std::string hyperlink = R"(=HYPERLINK("http://x","y"))";
  s.store->worker(run, 90, hyperlink, "human", -1.5);  // a negative time: a number all the same
  s.store->worker(run, 91, "-5", "+SUM(1,1)", 2);
  s.store->worker(run, 92, "@cmd", "human", 0.25);
  s.store->flush();
  const HttpResponse r =
      s.call("GET", "/api/admin/export?run=" + std::to_string(run) + "&table=workers");
  REQUIRE(r.status == 200);
  REQUIRE(r.stream);
  const std::string body = drain(r);
  INFO(body);
  const std::vector<csv::Record> rows = csv::parse(body);
  REQUIRE(rows.size() >= 4);
  CHECK(rows[0] == csv::Record{"worker", "name", "kind", "joined_t", "left_t"});
  std::map<std::string, csv::Record> by_worker;
  for (std::size_t i = 1; i < rows.size(); ++i) {
    REQUIRE(rows[i].size() == 5);
    CHECK(csv::is_number(rows[i][0]));
    CHECK(csv::is_number(rows[i][3]));
    by_worker[rows[i][0]] = rows[i];
  }
  CHECK(by_worker["90"] == csv::Record{"90", "'" + hyperlink, "human", "-1.5", ""});
  CHECK(by_worker["91"] == csv::Record{"91", "'-5", "'+SUM(1,1)", "2", ""});
  CHECK(by_worker["92"] == csv::Record{"92", "'@cmd", "human", "0.25", ""});
}

TEST_CASE("study controls: call, switch during a flight, plan, next, end", "[admin][study]") {
  Server s("study", /*study=*/true);
  CHECK(s.post("call", json::object())["called"] == 2);  // the two bots: the flight starts
  REQUIRE(s.until([&] { return s.run->state()->active; }));
  const std::int64_t first = s.run->run_id();
  const json live = json::parse(*s.dash->tick());
  CHECK(live["lobby"]["flight"] == "flying");
  CHECK(live["lobby"]["plan"][0]["state"] == "flying");
  CHECK(live["run"]["index"] == 0);
  CHECK(live["run"]["duration_s"] == 600);

  const json sw = s.post("aggregator", {{"name", "leader"}});
  CHECK(sw["run"] == first + 1);
  REQUIRE(s.until([&] { return s.run->state()->aggregator == "leader"; }));
  CHECK(s.dash->tick()->find(R"("state":"flown")") != std::string::npos);

  s.post("plan", {{"runs", {{{"scenario", "nowhere"}, {"aggregator", "mob"}, {"duration_s", 5}}}}},
         400);
  s.post("plan",
         {{"runs",
           {{{"scenario", "dynamic-blocked-path"}, {"aggregator", "mob"}, {"duration_s", -1}}}}},
         400);
  CHECK(s.post("plan", {{"runs",
                         {{{"scenario", "dynamic-blocked-path"},
                           {"aggregator", "majority"},
                           {"duration_s", 30}}}}})["runs"] == 1);
  s.post("next", json::object());
  REQUIRE(s.until([&] { return s.run->state()->scenario->name == "dynamic-blocked-path"; }));
  CHECK(s.run->state()->aggregator == "majority");
  s.post("kick", {{"assignment", "A404"}, {"reason", "x"}}, 404);
  s.post("start", json::object(), 409);  // no call is on
  s.post("end", {{"release_lobby", true}});
  REQUIRE(s.until([&] { return !s.run->state()->active; }));
  s.post("end", json::object(), 409);
  CHECK(s.count("SELECT COUNT(*) FROM runs") == 3);
  CHECK(s.count("SELECT COUNT(*) FROM runs WHERE id = " + std::to_string(first) +
                " AND outcome = 'switched'") == 1);
  CHECK(s.count("SELECT COUNT(*) FROM runs WHERE id = " + std::to_string(first + 1) +
                " AND outcome = 'skipped'") == 1);
  CHECK(s.count("SELECT COUNT(*) FROM admin_actions WHERE action = 'plan'") == 3);
}
