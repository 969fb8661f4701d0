// The dashboard over real loopback sockets against the real binary: the
// token on HTTP and on /ws/admin, the live view pushed, controls that change
// what a worker's page is told, a CSV export parsed as CSV with the stored
// row count, and the admin's actions still in the file after a SIGKILL. And
// what an attacker tries: idle sockets that never send the token (from
// several addresses: any 127.0.0.0/8 address is this machine), requests
// without a token, workerIds that a spreadsheet would run as formulas.
#include <algorithm>
#include <catch2/catch.hpp>
#include <cctype>
#include <memory>
#include <nlohmann/json.hpp>
#include <thread>

#include "tests/support/csv.hpp"
#include "tests/support/loopback.hpp"
#include "tests/support/server_process.hpp"

using namespace loopback;
using nlohmann::json;

namespace {

const std::string admin = "socket-admin-token-0123456789";

std::string target(const std::string& worker, const std::string& assignment) {
  return "/ws?workerId=" + worker + "&assignmentId=" + assignment +
         "&hitId=HIT1&turkSubmitTo=http%3A%2F%2F127.0.0.1%3A9";
}

// The next phase message with `phase`.
json until_phase(Client& c, const std::string& phase, std::chrono::milliseconds limit = 8000ms) {
  const auto end = std::chrono::steady_clock::now() + limit;
  while (std::chrono::steady_clock::now() < end) {
    json m = c.until("phase", std::chrono::duration_cast<std::chrono::milliseconds>(
                                  end - std::chrono::steady_clock::now()));
    if (m.is_null() || m["phase"] == phase) return m;
  }
  return nullptr;
}

// The next live message for which `ok` holds.
template <class F>
json until_live(Client& c, F&& ok, std::chrono::milliseconds limit = 8000ms) {
  const auto end = std::chrono::steady_clock::now() + limit;
  while (std::chrono::steady_clock::now() < end) {
    json m = c.until("live", std::chrono::duration_cast<std::chrono::milliseconds>(
                                 end - std::chrono::steady_clock::now()));
    if (m.is_null() || ok(m)) return m;
  }
  return nullptr;
}

const json* crowd_row(const json& live, const std::string& name) {
  for (const json& r : live["crowd"])
    if (r["name"] == name) return &r;
  return nullptr;
}

int post_status(unsigned short port, const std::string& action, const json& body,
                const std::string& token = admin) {
  return static_cast<int>(
      fetch(port, http::verb::post, "/api/admin/" + action, token, body.dump()).result_int());
}

// A dashboard from `from` that has sent the token.
std::unique_ptr<From> dashboard(unsigned short port, const std::string& from) {
  auto d = std::make_unique<From>(port, "/ws/admin", from);
  if (!d->ec) d->send(json{{"type", "auth"}, {"token", admin}}.dump());
  return d;
}

// How many sockets the server counts among the dashboards (/api/health).
int dashboards_open(unsigned short port) {
  const json health = json::parse(fetch(port, http::verb::get, "/api/health").body());
  return health.at("limits").at("admin").at("open").get<int>();
}

// `text` for a URL's query: every byte but the unreserved ones escaped.
std::string url_encoded(const std::string& text) {
  static constexpr char hex[] = "0123456789ABCDEF";
  std::string out;
  for (const char c : text) {
    const auto b = static_cast<unsigned char>(c);
    if (std::isalnum(b) || c == '-' || c == '_' || c == '.' || c == '~') {
      out += c;
    } else {
      out += '%';
      out += hex[b >> 4];
      out += hex[b & 15];
    }
  }
  return out;
}

double seconds_since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

}  // namespace

TEST_CASE("the dashboard over sockets: token, live view, controls a worker sees, CSV export",
          "[admin][socket]") {
  const fs::path dir = fresh_dir("admin-socket");
  const fs::path db = dir / "a.db";
  ServerProcess server(
      db, {"--study", "--set", "admin.token=" + admin, "--set",
           "study.plan=figure-of-eight:borda:600,figure-of-eight:mob:600,study.call_warning_s=0"});
  const unsigned short port = server.port();

  // HTTP: 401 without the token or with a wrong one; the page with it.
  CHECK(fetch(port, http::verb::get, "/api/admin/runs").result_int() == 401);
  CHECK(fetch(port, http::verb::get, "/api/admin/runs", "wrong").result_int() == 401);
  CHECK(fetch(port, http::verb::get, "/api/admin/runs", admin).result_int() == 200);
  CHECK(fetch(port, http::verb::get, "/admin").result_int() == 401);
  const auto page = fetch(port, http::verb::get, "/admin?token=" + admin);
  CHECK(page.result_int() == 200);
  CHECK(page[http::field::cache_control] == "no-store");
  CHECK(fetch(port, http::verb::get, "/admin/admin.js").result_int() == 200);
  CHECK(post_status(port, "call", json::object(), "") == 401);

  // /ws/admin: a wrong token is told so and closed.
  {
    Client wrong(port, "/ws/admin");
    wrong.send(R"({"type":"auth","token":"nope"})");
    CHECK(wrong.until("error")["code"] == "unauthorized");
    CHECK(wrong.read(2000ms).empty());  // closed
  }
  {
    Client silent(port, "/ws/admin");
    silent.send("not json");
    CHECK(silent.until("error")["code"] == "unauthorized");
  }
  Client dash(port, "/ws/admin");
  dash.send(json{{"type", "auth"}, {"token", admin}}.dump());
  const json hello = dash.until("hello");
  REQUIRE(hello.is_object());
  CHECK(hello["mode"] == "study");
  CHECK(hello["live"]["lobby"]["plan"].size() == 2);

  // A worker arrives: the dashboard shows them waiting.
  Client w(port, target("W1", "A1"));
  REQUIRE(until_phase(w, "lobby").is_object());
  json seen = until_live(dash, [](const json& m) {
    const json* r = crowd_row(m, "W1");
    return r != nullptr && (*r)["phase"] == "lobby";
  });
  REQUIRE(seen.is_object());

  // Call: the worker is called, confirms, flies; their votes reach the timeline.
  REQUIRE(post_status(port, "call", json::object()) == 200);
  REQUIRE(until_phase(w, "called").is_object());
  w.send(R"({"type":"ready"})");
  const json flying = until_phase(w, "flying");
  REQUIRE(flying.is_object());
  CHECK(flying["run"]["aggregator"] == "borda");
  const std::int64_t first =
      until_live(dash, [](const json& m) { return m["run"]["active"] == true; })["run"]["id"]
          .get<std::int64_t>();
  int member = -1;
  for (int i = 0; i < 12; ++i) {
    w.send(json{{"type", "vote"}, {"action", i % 3 == 0 ? "left" : "forward"}}.dump());
    std::this_thread::sleep_for(120ms);
  }
  seen = until_live(dash, [&](const json& m) {
    const json* r = crowd_row(m, "W1");
    if (r != nullptr) member = (*r)["member"].get<int>();
    return !m["votes"].empty() && member >= 0 && m["votes"][0][1] == member;
  });
  REQUIRE(seen.is_object());
  CHECK(crowd_row(seen, "W1")->at("phase") == "flying");

  // The round trip of the server's pings (every 5 s) reaches the crowd table;
  // the worker's client answers pings while it reads.
  for (const auto until = std::chrono::steady_clock::now() + 6s;
       std::chrono::steady_clock::now() < until;)
    w.read(1000ms);
  const json timed = until_live(dash, [](const json& m) {
    const json* r = crowd_row(m, "W1");
    return r != nullptr && (*r)["latency_ms"].is_number();
  });
  REQUIRE(timed.is_object());
  CHECK(crowd_row(timed, "W1")->at("latency_ms").get<double>() >= 0);
  CHECK(crowd_row(timed, "W1")->at("latency_ms").get<double>() < 1000);

  // The switch: the worker is told of the new run, with mob.
  REQUIRE(post_status(port, "aggregator", {{"name", "mob"}}) == 200);
  json next;
  for (int i = 0; i < 5 && (next.is_null() || next["run"]["aggregator"] != "mob"); ++i)
    next = until_phase(w, "flying");
  REQUIRE(next.is_object());
  CHECK(next["run"]["aggregator"] == "mob");
  CHECK(until_live(dash, [&](const json& m) {
          return m["run"]["id"] == first + 1 && m["run"]["aggregator"] == "mob";
        }).is_object());

  // Hold: the dashboard says so. Kick: the worker is told and removed.
  REQUIRE(post_status(port, "hold", {{"on", true}}) == 200);
  CHECK(until_live(dash, [](const json& m) { return m["run"]["held"] == true; }).is_object());
  REQUIRE(post_status(port, "kick", {{"assignment", "A1"}, {"reason", "testing the kick"}}) == 200);
  const json kicked = until_phase(w, "dropped");
  REQUIRE(kicked.is_object());
  CHECK(kicked["exit"] == "kicked");
  CHECK(until_live(dash, [](const json& m) {
          const json* r = crowd_row(m, "W1");
          return r != nullptr && (*r)["phase"] == "dropped";
        }).is_object());
  REQUIRE(post_status(port, "end", json::object()) == 200);

  // The first run's votes as CSV: chunked, parsed, as many rows as stored.
  // Committed: the run's end is queued after its votes, so once it is in the file they are.
  REQUIRE(eventually([&] {
    return Db(db).scalar("SELECT COUNT(*) FROM runs WHERE ended_at IS NOT NULL AND id = " +
                         std::to_string(first)) == 1;
  }));
  const auto csv = fetch(port, http::verb::get,
                         "/api/admin/export?run=" + std::to_string(first) + "&table=votes", admin);
  REQUIRE(csv.result_int() == 200);
  CHECK(csv[http::field::content_type] == "text/csv; charset=utf-8");
  CHECK(csv.chunked());
  const std::string& body = csv.body();
  std::vector<std::string> rows;
  for (std::size_t at = 0; at < body.size();) {
    const std::size_t end = body.find("\r\n", at);
    REQUIRE(end != std::string::npos);  // every line ends with CRLF
    rows.push_back(body.substr(at, end - at));
    at = end + 2;
  }
  REQUIRE(rows.size() >= 2);
  CHECK(rows[0] == "t,worker,action,accepted,reason");
  for (std::size_t i = 1; i < rows.size(); ++i) {
    INFO(rows[i]);
    CHECK(std::count(rows[i].begin(), rows[i].end(), ',') == 4);
    CHECK(rows[i].find("," + std::to_string(member) + ",") != std::string::npos);
  }
  Db log(db);
  CHECK(static_cast<double>(rows.size() - 1) ==
        log.scalar("SELECT COUNT(*) FROM votes WHERE run = " + std::to_string(first)));

  // What the operator did is in the file, even after a SIGKILL (once committed).
  REQUIRE(eventually([&] { return Db(db).scalar("SELECT COUNT(*) FROM admin_actions") == 5; }));
  server.stop(SIGKILL);
  Db after(db);
  CHECK(after.scalar("SELECT COUNT(*) FROM admin_actions") == 5);  // call, switch, hold, kick, end
  CHECK(after.scalar("SELECT COUNT(*) FROM admin_actions WHERE action = 'kick' AND run = " +
                     std::to_string(first + 1)) == 1);
  CHECK(after.text("SELECT address FROM admin_actions WHERE action = 'call'") == "127.0.0.1");
}

TEST_CASE("sixteen idle /ws/admin sockets from four addresses do not keep the dashboard out",
          "[admin][socket]") {
  const fs::path dir = fresh_dir("admin-idle");
  ServerProcess server(dir / "a.db", {"--set", "admin.token=" + admin});
  const unsigned short port = server.port();
  // The attack: 4 sockets (the cap per address) from each of 4 addresses,
  // none of them sending the token.
  std::vector<std::unique_ptr<From>> idle;
  for (int a = 2; a <= 5; ++a)
    for (int i = 0; i < 4; ++i) {
      idle.push_back(std::make_unique<From>(port, "/ws/admin", "127.0.0." + std::to_string(a)));
      INFO("idle socket " << idle.size() << ": " << idle.back()->ec.message());
      REQUIRE_FALSE(idle.back()->ec);
    }
  CHECK(dashboards_open(port) == 0);  // none of them counts among the 16
  // The real dashboard connects at once and gets its data.
  const std::unique_ptr<From> dash = dashboard(port, "127.0.0.1");
  INFO("the dashboard's upgrade: " << dash->response.result_int() << " " << dash->ec.message());
  REQUIRE_FALSE(dash->ec);
  const json hello = dash->until("hello");
  REQUIRE(hello.is_object());
  CHECK(hello["mode"] == "demo");
  CHECK(dash->until("live").is_object());
  CHECK(dashboards_open(port) == 1);
  // Each idle socket was told why it was closed (it has read nothing since).
  for (const auto& s : idle) {
    const json e = s->until("error", 10000ms);
    REQUIRE(e.is_object());
    CHECK(e["code"] == "auth_timeout");
  }
}

TEST_CASE("a /ws/admin socket without a token is told and closed after about 5 s",
          "[admin][socket]") {
  const fs::path dir = fresh_dir("admin-deadline");
  ServerProcess server(dir / "a.db", {"--set", "admin.token=" + admin});
  const unsigned short port = server.port();
  From idle(port, "/ws/admin", "127.0.0.1");
  REQUIRE_FALSE(idle.ec);
  const auto opened = std::chrono::steady_clock::now();
  // One read with a deadline: the error comes at about 5 s (5 s of slack for
  // a loaded machine under the sanitizers).
  const json e = idle.until("error", 10000ms);
  const double told_s = seconds_since(opened);
  REQUIRE(e.is_object());
  CHECK(e["code"] == "auth_timeout");
  CHECK(told_s > 4.5);
  CHECK(told_s < 10);
  // Then the close: 1008, the code as its reason.
  CHECK(idle.read(3000ms).empty());
  CHECK(idle.ec == websocket::error::closed);
  CHECK(idle.ws.reason().code == websocket::close_code::policy_error);
  const auto& why = idle.ws.reason().reason;
  CHECK(std::string(why.data(), why.size()) == "auth_timeout");
  CHECK(seconds_since(opened) < 10);
  // A dashboard that takes a moment to send its token is still in time.
  From slow(port, "/ws/admin", "127.0.0.1");
  REQUIRE_FALSE(slow.ec);
  std::this_thread::sleep_for(200ms);
  slow.send(json{{"type", "auth"}, {"token", admin}}.dump());
  CHECK(slow.until("hello").is_object());
}

TEST_CASE("only dashboards with the token count: 16 in all, 4 per address, then told so",
          "[admin][socket]") {
  const fs::path dir = fresh_dir("admin-budget");
  ServerProcess server(dir / "a.db", {"--set", "admin.token=" + admin});
  const unsigned short port = server.port();
  std::vector<std::unique_ptr<From>> connected;
  for (int a = 2; a <= 5; ++a)
    for (int i = 0; i < 4; ++i) {
      connected.push_back(dashboard(port, "127.0.0." + std::to_string(a)));
      INFO("dashboard " << connected.size());
      REQUIRE(connected.back()->until("hello").is_object());
    }
  CHECK(dashboards_open(port) == 16);
  // The 17th has the token: it is upgraded, then told that there are too many.
  const std::unique_ptr<From> extra = dashboard(port, "127.0.0.6");
  REQUIRE_FALSE(extra->ec);
  const json full = extra->until("error");
  REQUIRE(full.is_object());
  CHECK(full["code"] == "too_many_dashboards");
  CHECK(full["message"].get<std::string>().find("16") != std::string::npos);
  CHECK(extra->read(3000ms).empty());
  CHECK(extra->ws.reason().code == websocket::close_code::try_again_later);
  // One from 127.0.0.3 leaves: a 5th from 127.0.0.2 is refused for its
  // address, one from elsewhere takes the place.
  connected[4].reset();
  const auto end = std::chrono::steady_clock::now() + 5s;
  while (dashboards_open(port) != 15 && std::chrono::steady_clock::now() < end)
    std::this_thread::sleep_for(50ms);
  REQUIRE(dashboards_open(port) == 15);
  const std::unique_ptr<From> fifth = dashboard(port, "127.0.0.2");
  const json mine = fifth->until("error");
  REQUIRE(mine.is_object());
  CHECK(mine["code"] == "too_many_dashboards");
  CHECK(mine["message"].get<std::string>().find("your address") != std::string::npos);
  const std::unique_ptr<From> other = dashboard(port, "127.0.0.6");
  CHECK(other->until("hello").is_object());
  CHECK(dashboards_open(port) == 16);
}

TEST_CASE("requests without a token do not lock the dashboard out, wrong tokens do",
          "[admin][socket]") {
  const fs::path dir = fresh_dir("admin-no-token");
  ServerProcess server(dir / "a.db", {"--set", "admin.token=" + admin});
  const unsigned short port = server.port();
  for (int i = 0; i < 20; ++i) {
    INFO("request " << i);
    CHECK(fetch(port, http::verb::get, "/api/admin/runs").result_int() == 401);
  }
  {  // the socket's auth message with an empty token: refused, not counted
    From empty(port, "/ws/admin", "127.0.0.1");
    empty.send(R"({"type":"auth","token":""})");
    CHECK(empty.until("error")["code"] == "unauthorized");
  }
  CHECK(fetch(port, http::verb::get, "/api/admin/runs", admin).result_int() == 200);
  const std::unique_ptr<From> dash = dashboard(port, "127.0.0.1");
  CHECK(dash->until("hello").is_object());
  // Ten wrong tokens: then 429, the right token too, and the socket is refused.
  for (int i = 0; i < 10; ++i) {
    INFO("wrong token " << i);
    CHECK(fetch(port, http::verb::get, "/api/admin/runs", "wrong-" + std::to_string(i))
              .result_int() == 401);
  }
  const auto limited = fetch(port, http::verb::get, "/api/admin/runs", admin);
  CHECK(limited.result_int() == 429);
  const auto retry_after = limited[http::field::retry_after];
  CHECK(std::stoi(std::string(retry_after.data(), retry_after.size())) > 0);
  const std::unique_ptr<From> refused = dashboard(port, "127.0.0.1");
  CHECK(refused->until("error")["code"] == "too_many_attempts");
  // Another address is not locked out.
  const std::unique_ptr<From> elsewhere = dashboard(port, "127.0.0.2");
  CHECK(elsewhere->until("hello").is_object());
}

TEST_CASE("the workers CSV opened back: formulas in workerIds are text, numbers stay numbers",
          "[admin][socket]") {
  const fs::path dir = fresh_dir("admin-csv");
  ServerProcess server(dir / "a.db", {"--set", "admin.token=" + admin});
  const unsigned short port = server.port();
  const std::vector<std::string> names = {R"(=HYPERLINK("http://x","y"))", "+SUM(1,1)", "@cmd"};
  std::vector<std::unique_ptr<Client>> workers;
  for (const std::string& name : names) {
    INFO(name);
    workers.push_back(std::make_unique<Client>(port, "/ws?workerId=" + url_encoded(name)));
    REQUIRE(workers.back()->until("welcome").is_object());
  }
  const json overview =
      json::parse(fetch(port, http::verb::get, "/api/admin/overview", admin).body());
  const std::int64_t run = overview.at("live").at("run").at("id").get<std::int64_t>();
  const auto table = [&](const std::string& name) {
    const auto r = fetch(port, http::verb::get,
                         "/api/admin/export?run=" + std::to_string(run) + "&table=" + name, admin);
    REQUIRE(r.result_int() == 200);
    INFO(r.body());
    return csv::parse(r.body());
  };
  // Each worker's row, its name as a spreadsheet must not run it: with a '
  // (committed within the store's 100 ms).
  std::vector<csv::Record> rows;
  const auto row_of = [&](const std::string& name) {
    return std::find_if(rows.begin(), rows.end(),
                        [&](const csv::Record& r) { return r.size() == 5 && r[1] == "'" + name; });
  };
  const auto all_there = [&] {
    return std::all_of(names.begin(), names.end(),
                       [&](const std::string& n) { return row_of(n) != rows.end(); });
  };
  const auto end = std::chrono::steady_clock::now() + 5s;
  rows = table("workers");
  while (!all_there() && std::chrono::steady_clock::now() < end) {
    std::this_thread::sleep_for(100ms);
    rows = table("workers");
  }
  REQUIRE_FALSE(rows.empty());
  CHECK(rows[0] == csv::Record{"worker", "name", "kind", "joined_t", "left_t"});
  for (const std::string& name : names) {
    INFO(name);
    const auto row = row_of(name);
    REQUIRE(row != rows.end());
    CHECK(row->at(2) == "human");
    CHECK(csv::is_number(row->at(0)));  // the member id and the join time: numbers
    CHECK(csv::is_number(row->at(3)));
  }
  for (std::size_t i = 1; i < rows.size(); ++i) {  // no name as it was given
    INFO(rows[i].at(1));
    CHECK(std::find(names.begin(), names.end(), rows[i].at(1)) == names.end());
  }
  // The trajectory begins at the scenario's start, (-0.495, -1.927), yaw
  // -2.08: negative numbers, written as numbers, never prefixed.
  const std::vector<csv::Record> trajectory = table("trajectory");
  REQUIRE(trajectory.size() >= 2);
  CHECK(trajectory[0].at(1) == "x");
  int negative = 0;
  std::string not_a_number;
  for (std::size_t i = 1; i < trajectory.size(); ++i)
    for (const std::string& field : trajectory[i]) {
      if (!csv::is_number(field) && not_a_number.empty()) not_a_number = field;
      if (field.starts_with("-")) ++negative;
    }
  CHECK(not_a_number.empty());
  CHECK(negative > 0);
}
