// A study's whole life over real loopback sockets against the real binary:
// MTurk's URL parameters in, phase messages out, the admin's call, the plan's
// runs, the submit form's target, and the log (assignments, phases, pay)
// read back from the SQLite file after the server stopped.
#include <signal.h>

#include <atomic>
#include <set>
#include <thread>

#include "tests/support/loopback.hpp"
#include "tests/support/server_process.hpp"

using namespace loopback;

namespace {

const std::string admin = "test-admin-token-0123456789";

std::vector<std::string> study_args(const std::string& sets) {
  // Two --set flags: they add up.
  // The call at once, as before its warning (tested on its own).
  std::vector<std::string> a = {"--study", "--set",
                                "admin.token=" + admin + ",study.call_warning_s=0"};
  if (!sets.empty()) a.insert(a.end(), {"--set", sets});
  return a;
}

std::string target(const std::string& worker, const std::string& assignment,
                   const std::string& token = {}) {
  std::string t = "/ws?workerId=" + worker + "&assignmentId=" + assignment +
                  "&hitId=HIT1&turkSubmitTo=http%3A%2F%2F127.0.0.1%3A9";
  if (!token.empty()) t += "&token=" + token;
  return t;
}

// Reads until a phase message with `phase` (any phase message when empty).
nlohmann::json until_phase(Client& c, const std::string& phase,
                           std::chrono::milliseconds limit = 8000ms) {
  const auto end = std::chrono::steady_clock::now() + limit;
  while (std::chrono::steady_clock::now() < end) {
    nlohmann::json m = c.until("phase", std::chrono::duration_cast<std::chrono::milliseconds>(
                                            end - std::chrono::steady_clock::now()));
    if (m.is_null()) return m;
    if (phase.empty() || m["phase"] == phase) return m;
  }
  return nullptr;
}

// W1 waits in the lobby of a study server on `db`, pinging every 0.5 s
// `pings` times; then the server is stopped with `sig`. Returns W1's token.
std::string wait_in_lobby(const fs::path& db, int pings, int sig) {
  ServerProcess server(db, study_args(""));
  Client w(server.port(), target("W1", "A1"));
  const std::string token = w.until("welcome").value("token", "");
  REQUIRE(until_phase(w, "lobby").is_object());
  for (int i = 0; i < pings; ++i) {
    std::this_thread::sleep_for(500ms);
    w.send(R"({"type":"ping"})");
  }
  const int status = server.stop(sig);
  if (sig == SIGTERM) CHECK(status == 0);
  return token;
}

}  // namespace

TEST_CASE("a study's life: preview, lobby, call, two runs, done, and the submit form", "[study]") {
  const fs::path dir = fresh_dir("study-life");
  const fs::path db = dir / "s.db";
  ServerProcess server(db, study_args("study.plan=figure-of-eight:mob:2,figure-of-eight:borda:2"));
  const unsigned short port = server.port();

  // Preview: the instructions, no place in the lobby, no votes.
  Client preview(port, "/ws?assignmentId=ASSIGNMENT_ID_NOT_AVAILABLE&hitId=HIT1");
  const nlohmann::json pw = preview.until("welcome");
  REQUIRE(pw["mode"] == "study");
  CHECK_FALSE(pw.contains("token"));
  CHECK(until_phase(preview, "preview")["message"].get<std::string>().find("Accept") !=
        std::string::npos);
  preview.vote("forward");
  CHECK(preview.until("error")["code"] == "not_flying");

  Client w(port, target("W1", "A1"));
  const nlohmann::json welcome = w.until("welcome");
  const std::string token = welcome.value("token", "");
  CHECK(!token.empty());
  const nlohmann::json lobby = until_phase(w, "lobby");
  REQUIRE(lobby.is_object());
  CHECK(lobby["waiting_pay_usd_per_min"].get<double>() > 0);
  w.vote("forward");
  CHECK(w.until("error")["code"] == "not_flying");

  // The admin's call: refused without the token, answered with it.
  CHECK(status_of(post(port, "/api/admin/call", "")) == 401);
  CHECK(status_of(post(port, "/api/admin/call", "wrong-token-wrong-token")) == 401);
  CHECK(status_of(get(port, "/api/admin/call")) == 401);
  const std::string called = post(port, "/api/admin/call", admin);
  REQUIRE(status_of(called) == 200);
  CHECK(nlohmann::json::parse(body_of(called))["called"] == 1);
  const nlohmann::json call = until_phase(w, "called");
  REQUIRE(call.is_object());
  CHECK(call["respond_within_s"].get<double>() > 0);
  w.send(R"({"type":"ready"})");
  const nlohmann::json flying = until_phase(w, "flying");
  REQUIRE(flying.is_object());
  CHECK(flying["run"]["index"] == 0);
  CHECK(flying["run"]["of"] == 2);
  const nlohmann::json state = w.until("state");
  REQUIRE(state.is_object());
  REQUIRE(w.you.is_object());  // the worker's own part, sent before its first state
  const auto member = w.you["id"].get<int>();
  w.vote("forward");
  CHECK(w.until("vote_ack").is_object());

  // Both runs flown: done, with the code and where the form goes.
  const nlohmann::json done = until_phase(w, "done", 10000ms);
  REQUIRE(done.is_object());
  CHECK(done["exit"] == "completed");
  CHECK(done["submit_to"] == "http://127.0.0.1:9/mturk/externalSubmit");
  CHECK(done["assignment_id"] == "A1");
  const std::string code = done["code"].get<std::string>();
  CHECK(code.size() >= 8);
  CHECK(server.stop(SIGTERM) == 0);

  Db log(db);
  CHECK(log.scalar("SELECT COUNT(*) FROM runs") == 2);
  CHECK(
      log.text("SELECT group_concat(aggregator) FROM (SELECT aggregator FROM runs ORDER BY id)") ==
      "mob,borda");
  CHECK(log.scalar("SELECT COUNT(DISTINCT run) FROM assignment_runs WHERE assignment = 'A1'") == 2);
  // One member in both runs: the same id, in workers and assignment_runs.
  CHECK(log.scalar("SELECT COUNT(DISTINCT member) FROM assignment_runs") == 1);
  CHECK(log.scalar("SELECT member FROM assignment_runs LIMIT 1") == member);
  CHECK(log.scalar("SELECT COUNT(*) FROM workers WHERE name = 'W1' AND worker = " +
                   std::to_string(member)) == 2);
  CHECK(log.text("SELECT exit_status FROM assignments WHERE assignment = 'A1'") == "completed");
  CHECK(log.text("SELECT code FROM assignments WHERE assignment = 'A1'") == code);
  CHECK(log.text("SELECT group_concat(phase) FROM (SELECT phase FROM phases WHERE assignment = "
                 "'A1' ORDER BY at, id)") == "lobby,called,flying,done");
  CHECK(log.scalar("SELECT votes FROM pay WHERE assignment = 'A1'") >= 1);
  CHECK(log.scalar("SELECT waiting_s FROM pay WHERE assignment = 'A1'") > 0);
}

TEST_CASE("a missed call sends the worker back, too many drop it with its waiting pay", "[study]") {
  const fs::path db = fresh_dir("study-missed") / "s.db";
  ServerProcess server(db, study_args("study.call_response_s=1,study.max_missed_calls=2,"
                                      "study.plan=figure-of-eight:mob:30"));
  Client w(server.port(), target("W1", "A1"));
  REQUIRE(until_phase(w, "lobby").is_object());
  for (int call = 1; call <= 2; ++call) {
    REQUIRE(status_of(post(server.port(), "/api/admin/call", admin)) == 200);
    REQUIRE(until_phase(w, "called").is_object());
    w.send(R"({"type":"ping"})");  // present, but never confirms
    const nlohmann::json after = until_phase(w, call == 1 ? "lobby" : "dropped");
    REQUIRE(after.is_object());
    CHECK(after["reason"] == "missed_call");
    if (call == 2) {
      CHECK(after["exit"] == "missed_calls");
      CHECK(!after["code"].get<std::string>().empty());
    }
  }
  server.stop(SIGTERM);
  Db log(db);
  CHECK(log.text("SELECT exit_status FROM assignments") == "missed_calls");
  CHECK(log.scalar("SELECT COUNT(*) FROM phases WHERE reason = 'missed_call'") == 2);
  CHECK(log.scalar("SELECT COUNT(*) FROM runs") == 0);  // nobody flew: no run was started
}

TEST_CASE("no heartbeat: away, back on a heartbeat, away too long: dropped", "[study]") {
  const fs::path db = fresh_dir("study-away") / "s.db";
  ServerProcess server(db, study_args("study.heartbeat_timeout_s=1,study.away_drop_s=2"));
  Client w(server.port(), target("W1", "A1"));
  REQUIRE(until_phase(w, "lobby").is_object());
  REQUIRE(until_phase(w, "away", 4000ms).is_object());
  w.send(R"({"type":"ping"})");
  const nlohmann::json back = until_phase(w, "lobby");
  REQUIRE(back.is_object());
  CHECK(back["reason"] == "back");
  REQUIRE(until_phase(w, "away", 4000ms).is_object());
  const nlohmann::json dropped = until_phase(w, "dropped", 5000ms);
  REQUIRE(dropped.is_object());
  CHECK(dropped["exit"] == "dropped");
  server.stop(SIGTERM);
  Db log(db);
  CHECK(log.text("SELECT group_concat(phase) FROM (SELECT phase FROM phases ORDER BY at, id)") ==
        "lobby,away,lobby,away,dropped");
}

TEST_CASE(
    "a pilot who only pings, or votes in one burst, is not a participant; one who votes "
    "throughout is",
    "[study][trust]") {
  const fs::path db = fresh_dir("study-attention") / "s.db";
  ServerProcess server(db,
                       study_args("study.plan=figure-of-eight:mob:12,study.min_votes_per_min=5"));
  Client pinger(server.port(), target("W1", "PING")), burst(server.port(), target("W2", "BURST")),
      pilot(server.port(), target("W3", "PILOT"));
  for (Client* c : {&pinger, &burst, &pilot}) REQUIRE(until_phase(*c, "lobby").is_object());
  REQUIRE(status_of(post(server.port(), "/api/admin/call", admin)) == 200);
  for (Client* c : {&pinger, &burst, &pilot}) {
    REQUIRE(until_phase(*c, "called").is_object());
    c->send(R"({"type":"ready"})");
  }
  for (Client* c : {&pinger, &burst, &pilot}) REQUIRE(until_phase(*c, "flying").is_object());
  // Twelve seconds of flight (two 10-s windows): the burst votes 5 times in
  // its first second (25 a minute, in one window of two), the pilot every 2 s,
  // the pinger never.
  for (int i = 0; i < 5; ++i) burst.vote(i % 2 ? "left" : "right");
  for (int s = 0; s < 6; ++s) {
    pinger.send(R"({"type":"ping"})");
    burst.send(R"({"type":"ping"})");
    pilot.vote(s % 2 ? "left" : "forward");
    std::this_thread::sleep_for(2s);
  }
  for (Client* c : {&pinger, &burst, &pilot}) REQUIRE(until_phase(*c, "done", 8000ms).is_object());
  CHECK(server.stop(SIGTERM) == 0);
  Db log(db);
  CHECK(log.text("SELECT group_concat(assignment) FROM (SELECT assignment FROM pay WHERE "
                 "participated = 1)") == "PILOT");
  CHECK(log.scalar("SELECT base_usd FROM pay WHERE assignment = 'PING'") == 0);
  CHECK(log.scalar("SELECT votes FROM pay WHERE assignment = 'PING'") == 0);
  CHECK(log.scalar("SELECT active_windows FROM pay WHERE assignment = 'PILOT'") >= 1);
}

TEST_CASE("a lobby timeout releases the worker with a code and its waiting pay", "[study]") {
  const fs::path db = fresh_dir("study-timeout") / "s.db";
  ServerProcess server(db, study_args("study.lobby_max_wait_s=2,study.waiting_pay_usd_per_min=6,"
                                      "study.base_reward_usd=0.25"));
  Client w(server.port(), target("W1", "A1"));
  REQUIRE(until_phase(w, "lobby").is_object());
  w.send(R"({"type":"ping"})");
  const nlohmann::json done = until_phase(w, "done", 6000ms);
  REQUIRE(done.is_object());
  CHECK(done["exit"] == "lobby_timeout");
  CHECK(!done["code"].get<std::string>().empty());
  // About 2 s at $0.10/s, and no base: it never flew (waiting alone is not taking part).
  CHECK(done["earned_usd"].get<double>() >= 0.2);
  CHECK(done["earned_usd"].get<double>() < 0.25);
  server.stop(SIGTERM);
  Db log(db);
  CHECK(log.text("SELECT exit_status FROM pay") == "lobby_timeout");
  CHECK(log.scalar("SELECT participated FROM pay") == 0);
  CHECK(log.scalar("SELECT base_usd FROM pay") == 0);
  CHECK(log.scalar("SELECT waiting_s FROM pay") == Approx(2).margin(0.3));
  CHECK(log.scalar("SELECT total_usd FROM pay") ==
        Approx(done["earned_usd"].get<double>()).margin(0.011));
}

TEST_CASE(
    "a reconnect with the token is the same member, without it refused, a second tab "
    "takes over",
    "[study]") {
  const fs::path db = fresh_dir("study-token") / "s.db";
  // Leader with fast elections, so that agreeing votes build a weight well
  // above the 0.5 a new member starts with.
  ServerProcess server(db, study_args("study.plan=figure-of-eight:leader:60,run.window_s=0.5,"
                                      "run.alpha=0.5"));
  std::string token;
  int member = -1;
  double weight = 0;
  {
    Client w(server.port(), target("W1", "A1"));
    token = w.until("welcome").value("token", "");
    REQUIRE(until_phase(w, "lobby").is_object());
    REQUIRE(status_of(post(server.port(), "/api/admin/call", admin)) == 200);
    REQUIRE(until_phase(w, "called").is_object());
    w.send(R"({"type":"ready"})");
    REQUIRE(until_phase(w, "flying").is_object());
    for (int i = 0; i < 15; ++i) {
      w.vote("forward");
      std::this_thread::sleep_for(200ms);
    }
    // The states queued while voting come first: read on to the current one.
    const double now_t =
        nlohmann::json::parse(body_of(get(server.port(), "/api/health")))["t"].get<double>();
    nlohmann::json st = w.until("state");
    for (int i = 0; i < 200 && st.is_object() && st["t"].get<double>() < now_t - 0.05; ++i)
      st = w.until("state");
    REQUIRE(st.is_object());
    REQUIRE(w.you.is_object());  // the newest of the worker's own part
    member = w.you["id"].get<int>();
    weight = w.you["weight"].get<double>();
    CHECK(weight > 0.8);
  }  // the socket closes
  // Someone who knows the workerId and assignmentId but not the token.
  Client thief(server.port(), target("W1", "A1", "1999999999.00ff"));
  const nlohmann::json refused = thief.until("error");
  CHECK(refused["code"] == "bad_token");
  CHECK(thief.read(2000ms).empty());  // closed
  Client nothing(server.port(), target("W1", "A1"));
  CHECK(nothing.until("error")["code"] == "bad_token");

  Client back(server.port(), target("W1", "A1", token));
  const nlohmann::json flying = until_phase(back, "flying");
  REQUIRE(flying.is_object());
  back.vote("forward");  // connected to the aggregator again: its weight is shown
  nlohmann::json state = back.until("state");
  for (int i = 0; i < 20 && state.is_object() &&
                  (!back.you.is_object() || back.you["weight"].get<double>() == 0);
       ++i)
    state = back.until("state");
  REQUIRE(state.is_object());
  REQUIRE(back.you.is_object());
  CHECK(back.you["id"].get<int>() == member);
  // The same weight (one election at most since: a fresh member would show 0.75 at most).
  CHECK(back.you["weight"].get<double>() == Approx(weight).margin(0.1));

  // A second tab with the token takes over; the first is told and closed.
  Client tab(server.port(), target("W1", "A1", token));
  REQUIRE(until_phase(tab, "flying").is_object());
  CHECK(back.until("error")["code"] == "taken_over");
  REQUIRE(tab.until("state").is_object());
  REQUIRE(tab.you.is_object());
  CHECK(tab.you["id"].get<int>() == member);
  server.stop(SIGTERM);
}

TEST_CASE("a worker who took part before is blocked, pages without an assignment are refused",
          "[study]") {
  const fs::path db = fresh_dir("study-repeat") / "s.db";
  ServerProcess server(db, study_args(""));
  Client first(server.port(), target("W1", "A1"));
  REQUIRE(until_phase(first, "lobby").is_object());
  Client again(server.port(), target("W1", "A2"));
  const nlohmann::json blocked = until_phase(again, "blocked");
  REQUIRE(blocked.is_object());
  CHECK(blocked["exit"] == "blocked");
  CHECK(blocked["submit_to"] == "");
  Client anonymous(server.port(), "/ws");
  CHECK(anonymous.until("error")["code"] == "anonymous_refused");
  server.stop(SIGTERM);
  Db log(db);
  CHECK(log.text("SELECT exit_status FROM assignments WHERE assignment = 'A2'") == "blocked");
}

TEST_CASE("a restart mid-lobby keeps the waiting pay and the worker's place", "[study]") {
  const fs::path db = fresh_dir("study-restart") / "s.db";
  const std::string token = wait_in_lobby(db, 4, SIGTERM);
  double waited = 0;
  {
    Db log(db);
    waited = log.scalar("SELECT waiting_s FROM pay WHERE assignment = 'A1'");
    CHECK(waited >= 1.9);
  }
  ServerProcess server(db, study_args(""));
  Client w(server.port(), target("W1", "A1", token));
  const nlohmann::json lobby = until_phase(w, "lobby");
  REQUIRE(lobby.is_object());
  CHECK(lobby["waiting_s"].get<double>() >= waited - 0.1);
  server.stop(SIGTERM);
  Db log(db);
  CHECK(log.scalar("SELECT waiting_s FROM pay WHERE assignment = 'A1'") >= waited);
  CHECK(log.text("SELECT group_concat(reason) FROM (SELECT reason FROM phases ORDER BY at, id)") ==
        "accept,server_restart,back");
}

TEST_CASE("a SIGKILL mid-lobby keeps the waiting pay up to the last heartbeat logged", "[study]") {
  const fs::path db = fresh_dir("study-kill") / "s.db";
  // 7 s in the lobby: a heartbeat is logged at least every 5 s.
  const std::string token = wait_in_lobby(db, 14, SIGKILL);
  ServerProcess server(db, study_args(""));
  Client w(server.port(), target("W1", "A1", token));
  const nlohmann::json lobby = until_phase(w, "lobby");
  REQUIRE(lobby.is_object());
  CHECK(lobby["waiting_s"].get<double>() >= 5);
  server.stop(SIGTERM);
  Db log(db);
  CHECK(log.scalar("SELECT waiting_s FROM pay WHERE assignment = 'A1'") >= 5);
}

TEST_CASE("bots wait in the lobby, answer the call and fly the plan", "[study]") {
  const fs::path db = fresh_dir("study-bots") / "s.db";
  std::vector<std::string> args = study_args("study.plan=figure-of-eight:mob:3");
  args.insert(args.end(), {"--bots", "optimal:2"});
  ServerProcess server(db, args);
  Client w(server.port(), target("W1", "A1"));
  const nlohmann::json lobby = until_phase(w, "lobby");
  REQUIRE(lobby.is_object());
  CHECK(lobby["crowd_waiting"] == 3);  // the worker and the two bots
  REQUIRE(status_of(post(server.port(), "/api/admin/call", admin)) == 200);
  REQUIRE(until_phase(w, "called").is_object());
  w.send(R"({"type":"ready"})");
  const nlohmann::json flying = until_phase(w, "flying");
  REQUIRE(flying.is_object());
  CHECK(flying["crowd_flying"] == 3);
  // The state counts the worker and the bots once the control loop has taken
  // the run (its first state may still be the idle one's).
  int crowd = -1;
  for (int i = 0; i < 20 && crowd != 3; ++i) {
    const nlohmann::json st = w.until("state");
    if (st.is_null()) break;
    crowd = st["crowd"].get<int>();
  }
  CHECK(crowd == 3);
  REQUIRE(until_phase(w, "done", 8000ms).is_object());
  server.stop(SIGTERM);
  Db log(db);
  CHECK(log.scalar("SELECT COUNT(*) FROM workers WHERE kind = 'optimal'") == 2);
  CHECK(log.scalar("SELECT COUNT(*) FROM votes v JOIN workers w ON w.run = v.run AND "
                   "w.worker = v.worker WHERE w.kind = 'optimal'") > 0);
  CHECK(log.scalar("SELECT COUNT(*) FROM assignments") == 1);  // bots are not assignments
}

TEST_CASE("100 workers arriving while the flight is called: nobody admitted twice or lost",
          "[study]") {
  const fs::path db = fresh_dir("study-race") / "s.db";
  // A hundred workers from one address: past the default cap per address.
  ServerProcess server(db, study_args("study.call_response_s=3,study.plan=figure-of-eight:mob:60,"
                                      "limits.workers_per_address=0,limits.members_per_minute=0"));
  const unsigned short port = server.port();
  constexpr int n = 100;
  std::vector<std::unique_ptr<Client>> clients(n);
  std::vector<std::string> phases(n);
  std::atomic<int> connected{0};
  std::vector<std::thread> threads;
  for (int i = 0; i < n; ++i)
    threads.emplace_back([&, i] {
      clients[i] =
          std::make_unique<Client>(port, target("W" + std::to_string(i), "A" + std::to_string(i)));
      ++connected;
    });
  // The call lands while they arrive.
  while (connected.load() < n / 2) std::this_thread::sleep_for(1ms);
  const std::string called = post(port, "/api/admin/call", admin);
  for (auto& t : threads) t.join();
  REQUIRE(status_of(called) == 200);
  // Everyone called confirms; the others stay in the lobby (and are called
  // at the next run's start).
  threads.clear();
  for (int i = 0; i < n; ++i)
    threads.emplace_back([&, i] {
      Client& c = *clients[i];
      for (nlohmann::json m = until_phase(c, "", 8000ms); m.is_object();
           m = until_phase(c, "", 8000ms)) {
        phases[i] = m["phase"];
        if (m["phase"] == "called") c.send(R"({"type":"ready"})");
        if (m["phase"] == "flying") break;
        if (m["phase"] == "lobby" && m["reason"] == "accept") {
          // arrived after the call: waits; a ping keeps it present
          c.send(R"({"type":"ping"})");
        }
        if (m["phase"] == "lobby" && m["crowd_flying"].get<int>() > 0) break;
      }
    });
  for (auto& t : threads) t.join();
  int flying = 0, waiting = 0;
  for (const std::string& p : phases) {
    flying += p == "flying" ? 1 : 0;
    waiting += p == "lobby" ? 1 : 0;
  }
  CHECK(flying + waiting == n);
  CHECK(flying >= 1);
  const std::string health = body_of(get(port, "/api/health"));
  const nlohmann::json h = nlohmann::json::parse(health);
  CHECK(h["study"]["assignments"].value("flying", 0) + h["study"]["assignments"].value("lobby", 0) +
            h["study"]["assignments"].value("called", 0) ==
        n);
  server.stop(SIGTERM);
  Db log(db);
  CHECK(log.scalar("SELECT COUNT(*) FROM assignments") == n);
  CHECK(log.scalar("SELECT COUNT(*) FROM phases WHERE reason = 'accept'") == n);
  CHECK(log.scalar("SELECT COUNT(DISTINCT assignment) FROM phases WHERE phase = 'flying'") ==
        flying);
  CHECK(log.scalar("SELECT COUNT(*) FROM assignment_runs") == flying);
  CHECK(log.scalar("SELECT COUNT(DISTINCT member) FROM assignment_runs") == flying);
}

TEST_CASE("a visit whose parameters are not text is refused, and the study lives on", "[study]") {
  const fs::path db = fresh_dir("study-bad-visit") / "s.db";
  ServerProcess server(db, study_args(""));
  // Not UTF-8, a control character, and an assignment id longer than MTurk's.
  for (const std::string& bad :
       {std::string("/ws?workerId=W1&assignmentId=%C3%28&hitId=H&turkSubmitTo=x"),
        std::string("/ws?workerId=W1&assignmentId=A1&hitId=%0A&turkSubmitTo=x"),
        "/ws?workerId=W1&assignmentId=" + std::string(200, 'a') + "&hitId=H&turkSubmitTo=x"}) {
    INFO(bad);
    Client c(server.port(), bad);
    const nlohmann::json e = c.until("error");
    REQUIRE(e.is_object());
    CHECK(e["code"] == "bad_request");
  }
  // The lobby works for the next worker, and nothing of the bad visits is kept.
  Client ok(server.port(), target("W2", "A2"));
  CHECK(until_phase(ok, "").is_object());
  CHECK(server.stop(SIGTERM) == 0);
  Db log(db);
  CHECK(log.scalar("SELECT COUNT(*) FROM assignments") == 1);
}

TEST_CASE("new assignments from one address count against its members per minute", "[study]") {
  const fs::path db = fresh_dir("study-members") / "s.db";
  ServerProcess server(db, study_args("limits.members_per_minute=2"));
  const unsigned short port = server.port();
  Client a(port, target("W1", "A1"));
  const std::string token = a.until("welcome").value("token", "");
  REQUIRE_FALSE(token.empty());
  Client b(port, target("W2", "A2"));
  REQUIRE(b.until("welcome").is_object());
  // A third new assignment within the minute is refused ...
  Client c(port, target("W3", "A3"));
  const nlohmann::json e = c.until("error");
  REQUIRE(e.is_object());
  CHECK(e["code"] == "too_many_members");
  // ... a preview is not an assignment, and a worker coming back is not new.
  Client preview(port, "/ws?assignmentId=ASSIGNMENT_ID_NOT_AVAILABLE&hitId=HIT1");
  CHECK(until_phase(preview, "preview").is_object());
  a.ws.close(websocket::close_code::normal);
  Client again(port, target("W1", "A1", token));
  CHECK(again.until("welcome").is_object());
  CHECK(server.stop(SIGTERM) == 0);
  Db log(db);
  CHECK(log.scalar("SELECT COUNT(*) FROM assignments") == 2);
}

TEST_CASE("a window of its own: a hand-off code moves the member once, and the alert is shown",
          "[study]") {
  const fs::path dir = fresh_dir("study-handoff");
  ServerProcess server(dir / "s.db", study_args(""));
  const unsigned short port = server.port();
  Client frame(port, target("W1", "A1"));
  const std::string token = frame.until("welcome").value("token", "");
  REQUIRE(until_phase(frame, "lobby").is_object());
  frame.send(R"({"type":"ping","alert":"on"})");
  CHECK(frame.until("pong").is_object());
  frame.send(R"({"type":"ping","alert":"loud"})");
  CHECK(frame.until("error")["code"] == "bad_alert");
  // The dashboard's crowd table shows it.
  const auto crowd = [&] {
    const std::string r = raw_http(port,
                                   "GET /api/admin/overview HTTP/1.1\r\nHost: x\r\nConnection: "
                                   "close\r\nAuthorization: Bearer " +
                                       admin + "\r\n\r\n");
    REQUIRE(status_of(r) == 200);
    return nlohmann::json::parse(body_of(r))["live"]["crowd"];
  };
  REQUIRE(crowd().size() == 1);
  CHECK(crowd()[0]["alert"] == "on");
  CHECK(crowd()[0]["missed_calls"] == 0);

  frame.send(R"({"type":"handoff"})");
  const nlohmann::json h = frame.until("handoff");
  REQUIRE(h.is_object());
  const std::string code = h["code"].get<std::string>();
  CHECK(code.size() == 32);
  CHECK(h["expires_in_s"].get<double>() > 0);
  // A page of another assignment cannot use it; a made-up code neither.
  {
    Client other(port, target("W2", "A2") + "&handoff=" + code);
    CHECK(other.until("error")["code"] == "bad_handoff");
  }
  {
    Client forged(port, target("W1", "A1") + "&handoff=" + std::string(32, 'a'));
    CHECK(forged.until("error")["code"] == "bad_handoff");
  }
  frame.send(R"({"type":"handoff"})");  // the earlier code was spent by A2's try
  const std::string fresh = frame.until("handoff")["code"].get<std::string>();
  Client window(port, target("W1", "A1") + "&handoff=" + fresh);
  const nlohmann::json welcome = window.until("welcome");
  REQUIRE(welcome["mode"] == "study");
  CHECK(!welcome.value("token", "").empty());
  const nlohmann::json moved = until_phase(window, "lobby");
  REQUIRE(moved.is_object());
  CHECK(moved["waiting_s"].get<double>() >= 0);
  CHECK(frame.until("error")["code"] == "popped_out");
  {
    Client replay(port, target("W1", "A1") + "&handoff=" + fresh);
    CHECK(replay.until("error")["code"] == "bad_handoff");
  }
  // The window's own token works on a reconnect; the frame's token takes it back.
  {
    Client back(port, target("W1", "A1", token));
    REQUIRE(until_phase(back, "lobby").is_object());
    CHECK(window.until("error")["code"] == "taken_over");
  }
  CHECK(crowd().size() == 1);  // one member throughout
  CHECK(server.stop(SIGTERM) == 0);
  Db log(dir / "s.db");
  CHECK(log.scalar("SELECT COUNT(*) FROM assignments") == 1);
  CHECK(log.text("SELECT group_concat(phase) FROM phases WHERE assignment = 'A1'") == "lobby");
}

TEST_CASE("the call's warning: lobby pages are told the call is coming, then called", "[study]") {
  const fs::path dir = fresh_dir("study-warning");
  ServerProcess server(dir / "s.db", study_args("study.call_warning_s=2"));
  const unsigned short port = server.port();
  Client w(port, target("W1", "A1"));
  REQUIRE(until_phase(w, "lobby").is_object());
  const std::string called = post(port, "/api/admin/call", admin);
  REQUIRE(status_of(called) == 200);
  const nlohmann::json warned = until_phase(w, "lobby");
  REQUIRE(warned.is_object());
  REQUIRE(warned["call_in_s"].is_number());
  CHECK(warned["call_in_s"].get<double>() > 1);
  CHECK(warned["call_in_s"].get<double>() <= 2);
  const auto t0 = std::chrono::steady_clock::now();
  for (int i = 0; i < 6; ++i) w.send(R"({"type":"ping"})");
  const nlohmann::json call = until_phase(w, "called", 5000ms);
  REQUIRE(call.is_object());
  CHECK(std::chrono::steady_clock::now() - t0 > 1s);
  CHECK(call["respond_within_s"].get<double>() > 15);  // study.call_response_s is 20
  CHECK(server.stop(SIGTERM) == 0);
}
