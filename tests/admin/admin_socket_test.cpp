// The dashboard over real loopback sockets against the real binary: the
// token on HTTP and on /ws/admin, the live view pushed, controls that change
// what a worker's page is told, a CSV export parsed as CSV with the stored
// row count, and the admin's actions still in the file after a SIGKILL.
#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>
#include <thread>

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

}  // namespace

TEST_CASE("the dashboard over sockets: token, live view, controls a worker sees, CSV export",
          "[admin][socket]") {
  const fs::path dir = fresh_dir("admin-socket");
  const fs::path db = dir / "a.db";
  ServerProcess server(db, {"--study", "--set", "admin.token=" + admin, "--set",
                            "study.plan=figure-of-eight:borda:600,figure-of-eight:mob:600"});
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
    w.read(200ms);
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
  std::this_thread::sleep_for(400ms);  // committed (the store's 100 ms, and the run's end)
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

  // What the operator did is in the file, even after a SIGKILL.
  std::this_thread::sleep_for(300ms);
  server.stop(SIGKILL);
  Db after(db);
  CHECK(after.scalar("SELECT COUNT(*) FROM admin_actions") == 5);  // call, switch, hold, kick, end
  CHECK(after.scalar("SELECT COUNT(*) FROM admin_actions WHERE action = 'kick' AND run = " +
                     std::to_string(first + 1)) == 1);
  CHECK(after.text("SELECT address FROM admin_actions WHERE action = 'call'") == "127.0.0.1");
}
