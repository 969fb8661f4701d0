// The live server over real loopback sockets, with Beast clients, against the
// real binary: votes fly the drone and land in SQLite; bad input gets its
// answer; video parses; a stalled viewer costs the others nothing; SIGKILL
// and SIGTERM keep the log intact.
#include <sqlite3.h>

#include <fstream>
#include <regex>
#include <sstream>
#include <thread>

#include <boost/asio.hpp>
#include <boost/beast.hpp>
#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include "sim/jpeg.hpp"
#include "tests/support/loopback.hpp"
#include "tests/support/scratch.hpp"
#include "tests/support/server_process.hpp"

using namespace loopback;  // the clients, and the aliases net, beast, http, websocket, tcp, fs

namespace {

// Reads `frames` parts of an MJPEG stream; returns the JPEGs.
std::vector<std::vector<std::uint8_t>> read_mjpeg(unsigned short port, int frames,
                                                  std::chrono::milliseconds limit = 10000ms) {
  net::io_context ioc;
  beast::tcp_stream s(ioc);
  s.connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), port));
  const std::string req = "GET /stream.mjpg HTTP/1.1\r\nHost: x\r\n\r\n";
  net::write(s, net::buffer(req));
  std::string data;
  std::vector<std::vector<std::uint8_t>> out;
  char buf[65536];
  s.expires_after(limit);
  std::size_t pos = 0;
  while (static_cast<int>(out.size()) < frames) {
    const auto [ec, n] = crowddrone::test::bounded_read_some(ioc, s, net::buffer(buf));
    data.append(buf, n);
    if (ec) break;
    for (;;) {
      const auto part = data.find("--frame\r\n", pos);
      if (part == std::string::npos) break;
      const auto hdr_end = data.find("\r\n\r\n", part);
      if (hdr_end == std::string::npos) break;
      const std::string headers = data.substr(part, hdr_end - part);
      const auto cl = headers.find("Content-Length: ");
      if (cl == std::string::npos) break;
      const std::size_t len = std::stoul(headers.substr(cl + 16));
      if (data.size() < hdr_end + 4 + len) break;
      out.emplace_back(data.begin() + static_cast<long>(hdr_end + 4),
                       data.begin() + static_cast<long>(hdr_end + 4 + len));
      pos = hdr_end + 4 + len;
    }
  }
  CHECK(data.rfind("HTTP/1.1 200 OK\r\nContent-Type: multipart/x-mixed-replace; boundary=frame",
                   0) == 0);
  return out;
}

// Runs a serve that is expected to stop by itself (an error at start).
std::pair<int, std::string> run_serve(const std::vector<std::string>& args) {
  std::string cmd = std::string("timeout 20 ") + CROWDDRONE_BIN + " serve --port 0";
  for (const std::string& a : args) cmd += " '" + a + "'";
  const fs::path err = crowddrone::test::scratch_file("serve-err");
  cmd += " > /dev/null 2> " + err.string();
  const int raw = std::system(cmd.c_str());
  std::ifstream in(err);
  std::stringstream text;
  text << in.rdbuf();
  return {WIFEXITED(raw) ? WEXITSTATUS(raw) : -1, text.str()};
}

}  // namespace

TEST_CASE("votes over the WebSocket fly the drone and are logged with the trajectory",
          "[ws][store]") {
  const fs::path dir = fresh_dir("votes");
  ServerProcess server(dir / "run.db", {"--aggregator", "mob"});
  Client c(server.port(), "/ws?workerId=TESTER&assignmentId=A1");
  const auto welcome = c.until("welcome");
  REQUIRE(welcome.is_object());
  // The state published after the join counts this worker (an earlier one may not).
  nlohmann::json first;
  for (int i = 0; i < 30 && !(first.is_object() && first["crowd"] == 1); ++i)
    first = c.until("state");
  REQUIRE(first.is_object());
  CHECK(first["crowd"] == 1);
  REQUIRE(c.you.is_object());
  CHECK_FALSE(c.state_before_you);  // the worker's own part comes before its first state
  CHECK(c.you["id"] == welcome["id"]);
  CHECK(c.you["last_vote"].is_null());
  // Let it take off (2.5 s of the run), then vote forward every 0.25 s for 4 s.
  nlohmann::json before;
  for (int i = 0; i < 200 && !(before.is_object() && before["t"].get<double>() >= 2.5); ++i)
    before = c.until("state");
  REQUIRE(before.is_object());
  int sent = 0, acks = 0;
  for (int i = 0; i < 16; ++i) {
    c.vote("forward");
    ++sent;
    if (c.until("vote_ack", 1000ms).is_object()) ++acks;
    std::this_thread::sleep_for(250ms);
  }
  const auto after = c.until("state");
  CHECK(acks == sent);
  CHECK(c.you["last_vote"] == "forward");  // the worker's own part changed: sent again
  const double yaw = before["pose"]["yaw"];
  const double dx = after["pose"]["x"].get<double>() - before["pose"]["x"].get<double>();
  const double dy = after["pose"]["y"].get<double>() - before["pose"]["y"].get<double>();
  const double along = dx * std::cos(yaw) + dy * std::sin(yaw);
  INFO("moved " << along << " m along the heading");
  CHECK(along > 2.0);  // ~4 s at up to 1 m/s
  CHECK(server.stop(SIGTERM) == 0);

  Db db(dir / "run.db");
  CHECK(db.scalar("SELECT COUNT(*) FROM votes v JOIN workers w ON w.run = v.run AND "
                  "w.worker = v.worker WHERE w.name = 'TESTER' AND v.accepted = 1 AND "
                  "v.action = 'forward'") == sent);
  CHECK(db.scalar("SELECT COUNT(*) FROM decisions") >= sent);
  const double duration = db.scalar("SELECT duration_s FROM runs");
  CHECK(duration > 6.0);
  // Samples at 50 Hz, none missing, up to the end of the run.
  const double samples = db.scalar("SELECT COUNT(*) FROM trajectory");
  CHECK(samples >= std::floor(duration * 50));
  CHECK(db.text("SELECT outcome FROM runs") == "stopped");
  CHECK(db.text("SELECT mode FROM runs") == "live");
  CHECK(db.scalar("SELECT COUNT(*) FROM workers WHERE name = 'TESTER' AND left_t IS NOT NULL") ==
        1);
}

TEST_CASE("bad WebSocket input: errors for bad messages, 1009 for big frames, floods limited",
          "[ws]") {
  const fs::path dir = fresh_dir("bad");
  // The vote flood below is within the messages' own limit (tested apart).
  ServerProcess server(dir / "run.db", {"--set", "limits.message_burst=100"});
  {
    Client c(server.port(), "/ws");
    REQUIRE(c.until("welcome").is_object());
    c.send("{not json");
    auto e = c.until("error");
    REQUIRE(e.is_object());
    CHECK(e["code"] == "bad_json");
    c.send(R"({"type":"teleport"})");
    e = c.until("error");
    CHECK(e["code"] == "unknown_type");
    c.send(R"({"type":"vote","action":"up"})");
    CHECK(c.until("error")["code"] == "bad_vote");
    c.send(R"({"type":"vote","action":7})");
    CHECK(c.until("error")["code"] == "bad_vote");
    c.send(R"({"type":"ping"})");
    CHECK(c.until("pong").is_object());  // the connection stayed

    // A flood: 60 votes at once against 10/s with a burst of 10.
    for (int i = 0; i < 60; ++i) c.vote("left");
    int acks = 0, limited = 0;
    for (int i = 0; i < 200; ++i) {
      const std::string m = c.read(500ms);
      if (m.empty()) break;
      const auto j = nlohmann::json::parse(m);
      if (j["type"] == "vote_ack") ++acks;
      if (j["type"] == "error" && j["code"] == "rate_limited") ++limited;
    }
    CHECK(acks >= 10);
    CHECK(acks < 20);
    CHECK(limited == 1);  // answered once
  }
  {
    Client c(server.port(), "/ws");
    REQUIRE(c.until("welcome").is_object());
    c.send(std::string(5000, 'x'));
    // The server closes with 1009 (message too big).
    beast::error_code ec;
    for (int i = 0; i < 50 && !ec; ++i) {
      beast::get_lowest_layer(c.ws).expires_after(3s);
      c.buffer.clear();
      ec = bounded(c.ioc, [&](auto h) { c.ws.async_read(c.buffer, std::move(h)); });
    }
    CHECK(ec == websocket::error::closed);
    CHECK(c.ws.reason().code == websocket::close_code::too_big);
  }
  CHECK(server.stop(SIGTERM) == 0);
  Db db(dir / "run.db");
  const double rejected =
      db.scalar("SELECT COUNT(*) FROM votes WHERE accepted = 0 AND reason = 'rate_limited'");
  const double accepted = db.scalar("SELECT COUNT(*) FROM votes WHERE accepted = 1");
  CHECK(rejected >= 40);
  CHECK(rejected + accepted == 60);  // every vote of the flood is logged
}

TEST_CASE("a quiet server's control loop keeps its real-time priority where permitted", "[live]") {
  const fs::path dir = crowddrone::test::scratch_dir("realtime");
  {
    ServerProcess server(dir / "rt.db", {"--bots", "optimal:3"});
    std::this_thread::sleep_for(std::chrono::seconds(3));
    const std::string log = server.stderr_text();
    INFO(log);
    // The loop thread's scheduling policy (field 41 of its stat; 1 = SCHED_FIFO).
    int policy = -1;
    for (const auto& task :
         fs::directory_iterator("/proc/" + std::to_string(server.pid()) + "/task")) {
      std::ifstream comm(task.path() / "comm");
      std::string name;
      std::getline(comm, name);
      if (name != "crowddrone-loop") continue;
      std::ifstream stat(task.path() / "stat");
      std::string text((std::istreambuf_iterator<char>(stat)), {});
      std::istringstream fields(text.substr(text.rfind(')') + 2));  // after "pid (comm) "
      std::string field;
      for (int i = 3; i <= 41 && fields >> field; ++i)
        if (i == 41) policy = std::stoi(field);
    }
    if (log.find("SCHED_FIFO is not permitted") != std::string::npos) {
      CHECK(policy == 0);  // said so, and runs at normal priority
    } else {
      CHECK_THAT(log, Catch::Contains("control loop: real-time priority (SCHED_FIFO 1)"));
      // A quiet loop is never busy half of a second. (On a loaded machine it
      // may fall 20 ms behind and give the priority back: that it says.)
      CHECK_THAT(log, !Catch::Contains("of the time busy"));
      if (log.find("back to normal priority") == std::string::npos) CHECK(policy == 1);
    }
  }
  fs::remove_all(dir);
}

TEST_CASE("HTTP: static files with their types, no way out of static/, 404 and 405", "[http]") {
  const fs::path dir = fresh_dir("http");
  ServerProcess server(dir / "run.db", {});
  const std::string index = get(server.port(), "/");
  CHECK(status_of(index) == 200);
  CHECK_THAT(index, Catch::Contains("Content-Type: text/html"));
  CHECK_THAT(get(server.port(), "/app.js"), Catch::Contains("Content-Type: text/javascript"));
  CHECK_THAT(get(server.port(), "/style.css"), Catch::Contains("Content-Type: text/css"));
  CHECK(status_of(get(server.port(), "/nothing-here.html")) == 404);
  const std::string health = get(server.port(), "/api/health");
  CHECK(status_of(health) == 200);
  CHECK_THAT(health, Catch::Contains("\"status\":\"ok\""));
  CHECK_THAT(get(server.port(), "/api/state"), Catch::Contains("\"type\":\"state\""));
  for (const char* evil : {"/../../../../etc/passwd", "/%2e%2e/%2e%2e/%2e%2e/etc/passwd",
                           "/..%2f..%2f..%2fetc%2fpasswd", "/%2E%2E%5C%2E%2E%5Cetc%5Cpasswd",
                           "/..\\..\\etc\\passwd", "//etc/passwd", "/static/../../etc/passwd",
                           "/app.js%00.html", "/%", "/%zz", "/./index.html"}) {
    const std::string r = get(server.port(), evil);
    INFO(evil);
    CHECK((status_of(r) == 404 || status_of(r) == 400));
    CHECK_THAT(r, !Catch::Contains("root:"));
  }
  CHECK(status_of(raw_http(server.port(),
                           "POST /api/health HTTP/1.1\r\nHost: x\r\nContent-Length: 2\r\n"
                           "Connection: close\r\n\r\nhi")) == 405);
  CHECK(status_of(raw_http(server.port(),
                           "POST / HTTP/1.1\r\nHost: x\r\nContent-Length: 100000\r\n\r\n")) == 413);
  CHECK(server.stop(SIGTERM) == 0);
}

TEST_CASE("slow requests time out, and past the connection limit clients get 503", "[http]") {
  const fs::path dir = fresh_dir("limits");
  ServerProcess server(dir / "run.db",
                       {"--set", "server.header_timeout_s=1,server.max_connections=4"});
  const auto t0 = std::chrono::steady_clock::now();
  const std::string partial = raw_http(server.port(), "GET / HTTP/1.1\r\nHost:", 5000ms);
  const double waited =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  CHECK(partial.empty());  // closed without an answer
  CHECK(waited > 0.8);
  CHECK(waited < 3.0);
  CHECK(server.stop(SIGTERM) == 0);

  // Four idle clients fill the server; their header timeout (10 s here) lasts
  // past the wait below, however loaded the machine.
  ServerProcess full(dir / "full.db",
                     {"--set", "server.header_timeout_s=10,server.max_connections=4"});
  net::io_context ioc;
  std::vector<std::unique_ptr<tcp::socket>> idle;
  for (int i = 0; i < 4; ++i) {
    idle.push_back(std::make_unique<tcp::socket>(ioc));
    idle.back()->connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), full.port()));
  }
  // The four are accepted and counted on the server's threads: wait for it
  // (up to 2 s on a loaded machine), rather than for a fixed time.
  std::string refused;
  for (int i = 0; i < 20 && status_of(refused) != 503; ++i) {
    std::this_thread::sleep_for(100ms);
    refused = get(full.port(), "/");
  }
  CHECK(status_of(refused) == 503);
  idle.clear();
  std::string back;
  for (int i = 0; i < 20 && status_of(back) != 200; ++i) {
    std::this_thread::sleep_for(100ms);
    back = get(full.port(), "/");
  }
  CHECK(status_of(back) == 200);  // capacity is back
  CHECK(full.stop(SIGTERM) == 0);
}

TEST_CASE("the MJPEG stream parses into decodable 640x480 JPEGs", "[video]") {
  const fs::path dir = fresh_dir("mjpeg");
  ServerProcess server(dir / "run.db", {});
  const auto frames = read_mjpeg(server.port(), 10);
  REQUIRE(frames.size() == 10);
  for (const auto& f : frames) {
    const crowddrone::sim::Image im = crowddrone::sim::decode_image(f);
    CHECK(im.width == 640);
    CHECK(im.height == 480);
  }
  CHECK(server.stop(SIGTERM) == 0);
}

TEST_CASE(
    "nobody watching, nothing is drawn: a viewer wakes the camera, and votes are timed "
    "to the frame that shows them",
    "[video]") {
  const fs::path dir = fresh_dir("idle");
  ServerProcess server(dir / "run.db", {"--bots", "optimal:2", "--aggregator", "mob"});
  const auto video = [&] {
    return nlohmann::json::parse(body_of(get(server.port(), "/api/health")))["video"];
  };
  nlohmann::json v;
  for (int i = 0; i < 50 && !(v.is_object() && v["idle"] == true); ++i) {
    std::this_thread::sleep_for(100ms);
    v = video();
  }
  REQUIRE(v["idle"] == true);
  const auto idle_frames = v["frames"].get<std::uint64_t>();
  std::this_thread::sleep_for(1000ms);  // bots fly; 30 frames would be drawn if anyone watched
  CHECK(video()["frames"].get<std::uint64_t>() == idle_frames);
  // A worker votes while nobody watches: no sample.
  Client c(server.port(), "/ws?workerId=IDLE");
  REQUIRE(c.until("welcome").is_object());
  c.vote("left");
  REQUIRE(c.until("vote_ack").is_object());
  std::this_thread::sleep_for(200ms);
  CHECK(video()["vote_to_frame_ms"]["samples"] == 0);

  // A viewer reads frames, and votes cast meanwhile are measured.
  std::thread voter([&] {
    for (int i = 0; i < 10; ++i) {
      std::this_thread::sleep_for(150ms);
      c.vote(i % 2 == 0 ? "forward" : "right");
    }
  });
  const auto frames = read_mjpeg(server.port(), 60);
  voter.join();
  CHECK(frames.size() == 60);
  v = video();
  CHECK(v["frames"].get<std::uint64_t>() >= idle_frames + 60);
  const auto samples = v["vote_to_frame_ms"]["samples"].get<std::uint64_t>();
  CHECK(samples >= 8);  // every vote cast while the viewer read (a last one may be unseen yet)
  CHECK(samples <= 10);
  const double p50 = v["vote_to_frame_ms"]["p50"], p99 = v["vote_to_frame_ms"]["p99"];
  CHECK(p50 > 0);
  CHECK(p99 < 400);  // the histogram's overflow bin (0.5 s and more) reads 500
  // The viewer left: idle again.
  for (int i = 0; i < 50 && video()["idle"] != true; ++i) std::this_thread::sleep_for(100ms);
  CHECK(video()["idle"] == true);
  CHECK(server.stop(SIGTERM) == 0);
}

TEST_CASE("a viewer that stops reading does not slow another", "[video]") {
  const fs::path dir = fresh_dir("stall");
  ServerProcess server(dir / "run.db", {});
  // The stalled viewer asks for the stream, with a tiny receive buffer, and never reads.
  net::io_context ioc;
  tcp::socket stalled(ioc);
  stalled.open(tcp::v4());
  stalled.set_option(net::socket_base::receive_buffer_size(4096));
  stalled.connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), server.port()));
  const std::string req = "GET /stream.mjpg HTTP/1.1\r\nHost: x\r\n\r\n";
  net::write(stalled, net::buffer(req));
  std::this_thread::sleep_for(1500ms);  // its socket buffers fill
  const auto t0 = std::chrono::steady_clock::now();
  const auto frames = read_mjpeg(server.port(), 60);
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  INFO("60 frames in " << s << " s");
  CHECK(frames.size() == 60);
  CHECK(s < 3.5);  // 30 fps: 2 s, with room for a loaded machine
  const std::string health = get(server.port(), "/api/health");
  CHECK_THAT(health, Catch::Contains("\"viewers\":2"));
  CHECK(server.stop(SIGTERM) == 0);
}

TEST_CASE("SIGKILL mid-run leaves an intact log with every committed row", "[store]") {
  const fs::path dir = fresh_dir("kill");
  {
    ServerProcess server(dir / "run.db", {"--bots", "optimal:3"});
    // Killed once the log holds 2.5 s of the run.
    REQUIRE(crowddrone::test::eventually(
        [&] { return Db(dir / "run.db").scalar("SELECT IFNULL(MAX(t), 0) FROM trajectory") > 2.5; },
        20s));
    CHECK(server.stop(SIGKILL) == 128 + SIGKILL);
  }
  Db db(dir / "run.db");
  CHECK(db.text("PRAGMA integrity_check") == "ok");
  const double max_t = db.scalar("SELECT MAX(t) FROM trajectory");
  const double count = db.scalar("SELECT COUNT(*) FROM trajectory");
  INFO("trajectory up to " << max_t << " s, " << count << " rows");
  CHECK(max_t > 2.0);  // commits at least every 100 ms: little is lost
  // Every sample up to the last commit is there: 50 Hz from t = 0, no gap.
  CHECK(count == std::round(max_t * 50) + 1);
  CHECK(db.scalar("SELECT COUNT(*) FROM votes") > 0);
  CHECK(db.text("SELECT outcome FROM runs").empty());  // it never got to end the run
}

TEST_CASE("serve: bad configuration and an unusable database are clear errors at start",
          "[config]") {
  const fs::path dir = fresh_dir("start");
  { std::ofstream(dir / "bad.json") << R"({"run": {"hold_s": -1}})"; }
  auto r = run_serve({"--config", (dir / "bad.json").string(), "--db", (dir / "x.db").string()});
  CHECK(r.first == 2);
  CHECK_THAT(r.second, Catch::Contains("run.hold_s"));
  r = run_serve({"--set", "video.fps=fast", "--db", (dir / "x.db").string()});
  CHECK(r.first == 2);
  CHECK_THAT(r.second, Catch::Contains("video.fps: expected a number"));
  r = run_serve({"--db", (dir / "a.db").string(), "--db", (dir / "b.db").string()});
  CHECK(r.first == 2);  // not silently the last one
  CHECK_THAT(r.second, Catch::Contains("'--db' given twice"));
  r = run_serve(
      {"--study", "--plan", "figure-of-eight:nonsense:10", "--db", (dir / "x.db").string()});
  CHECK(r.first == 2);
  CHECK_THAT(r.second, Catch::Contains("study.plan: unknown aggregator 'nonsense'"));
  r = run_serve({"--study", "--plan", "nowhere:mob:10", "--db", (dir / "x.db").string()});
  CHECK(r.first == 1);
  CHECK_THAT(r.second, Catch::Contains("nowhere"));
  r = run_serve({"--db", (dir / "missing" / "dir" / "x.db").string()});
  CHECK(r.first == 1);
  CHECK_THAT(r.second, Catch::Contains("cannot open the database"));
  { std::ofstream(dir / "ro.db") << ""; }
  fs::permissions(dir / "ro.db", fs::perms::owner_read);
  if (::geteuid() !=
      0) {  // root can write anything; the read-only case is tested in the store tests
    r = run_serve({"--db", (dir / "ro.db").string()});
    CHECK(r.first == 1);
  }
  { std::ofstream(dir / "junk.db") << std::string(8192, 'j'); }
  r = run_serve({"--db", (dir / "junk.db").string()});
  CHECK(r.first == 1);
  CHECK_THAT(r.second, Catch::Contains("junk.db"));
}

TEST_CASE("the 503 past the connection limit is a complete HTTP response", "[http]") {
  const fs::path dir = fresh_dir("busy");
  ServerProcess server(dir / "run.db", {"--set", "server.max_connections=1"});
  net::io_context ioc;
  tcp::socket holder(ioc);
  holder.connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), server.port()));
  std::this_thread::sleep_for(200ms);
  // A real HTTP client reads it: the body must be exactly as long as announced.
  beast::tcp_stream s(ioc);
  s.connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), server.port()));
  http::request<http::empty_body> req{http::verb::get, "/", 11};
  req.set(http::field::host, "x");
  http::write(s, req);
  beast::flat_buffer buffer;
  http::response<http::string_body> res;
  beast::error_code ec;
  s.expires_after(3s);
  ec = bounded(ioc, [&](auto h) { http::async_read(s, buffer, res, std::move(h)); });
  REQUIRE_FALSE(ec);
  CHECK(res.result_int() == 503);
  CHECK(res.body() == "server is at capacity\n");
  CHECK(res[http::field::retry_after] == "5");
  CHECK(server.stop(SIGTERM) == 0);
}

TEST_CASE("consecutive frames of a moving drone differ", "[video]") {
  const fs::path dir = fresh_dir("moving");
  ServerProcess server(dir / "run.db", {"--bots", "optimal:5"});
  // Off the ground and under way: 1.5 s of the run.
  REQUIRE(crowddrone::test::eventually(
      [&] {
        const std::string body = body_of(get(server.port(), "/api/state"));
        return !body.empty() && nlohmann::json::parse(body)["t"].get<double>() >= 1.5;
      },
      20s));
  const auto frames = read_mjpeg(server.port(), 31);
  REQUIRE(frames.size() == 31);
  int differ = 0;
  for (std::size_t i = 1; i < frames.size(); ++i) differ += frames[i] != frames[i - 1] ? 1 : 0;
  INFO(differ << " of 30 consecutive pairs differ");
  CHECK(differ >= 27);  // at 10 Hz poses two frames in three repeated
  CHECK(server.stop(SIGTERM) == 0);
}

TEST_CASE("closing one of a worker's two sockets leaves the other in the run", "[ws]") {
  const fs::path dir = fresh_dir("two-sockets");
  ServerProcess server(dir / "run.db", {});
  auto old_socket = std::make_unique<Client>(server.port(), "/ws?workerId=W2");
  const nlohmann::json welcome = old_socket->until("welcome");
  REQUIRE(welcome.is_object());
  const std::string token = welcome.value("token", "");
  REQUIRE_FALSE(token.empty());
  // The page reconnected, with the name's token: the old socket is told it was taken over.
  Client fresh(server.port(), "/ws?workerId=W2&token=" + token);
  REQUIRE(fresh.until("welcome") != nullptr);
  const nlohmann::json told = old_socket->until("error");
  REQUIRE(told.is_object());
  CHECK(told["code"] == "taken_over");
  beast::error_code ec;
  old_socket->ws.close(websocket::close_code::normal, ec);  // the server may have closed it first
  old_socket.reset();
  // The old socket's end is through (one worker session left) before the vote.
  const auto sessions = [&] {
    return nlohmann::json::parse(body_of(get(server.port(), "/api/health")))["workers"];
  };
  REQUIRE(crowddrone::test::eventually([&] { return sessions() == 1; }, 10s));
  fresh.vote("left");
  const nlohmann::json reply = fresh.until("vote_ack", 3000ms);
  CHECK(reply != nullptr);
  const std::string health = get(server.port(), "/api/health");
  CHECK_THAT(health, Catch::Contains("\"connected\":1"));
  CHECK(server.stop(SIGTERM) == 0);
}

TEST_CASE("the accept loop survives running out of descriptors", "[http]") {
  const fs::path dir = fresh_dir("emfile");
  // 128 descriptors: max_connections is clamped to what they leave room for
  // (the reserve covers the refusals under way, the store and the rest).
  ServerProcess server(dir / "run.db", {"--set", "server.request_timeout_s=2"},
                       {"prlimit", "--nofile=128:128"});
  CHECK_THAT(server.stderr_text(), Catch::Contains("server.max_connections lowered"));
  {
    net::io_context ioc;
    std::vector<std::unique_ptr<tcp::socket>> crowd;
    for (int i = 0; i < 200; ++i) {
      crowd.push_back(std::make_unique<tcp::socket>(ioc));
      beast::error_code ec;
      crowd.back()->connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), server.port()), ec);
    }
    std::this_thread::sleep_for(1000ms);
  }  // every client leaves
  // The server answers again within a few seconds.
  bool answered = false;
  for (int i = 0; i < 50 && !answered; ++i) {
    answered = status_of(get(server.port(), "/api/health")) == 200;
    if (!answered) std::this_thread::sleep_for(100ms);
  }
  CHECK(answered);
  // 200 clients against 64 places: the refusals stayed within the reserve
  // (with as many refusals as the reserve, the process ran out, and the
  // sanitizers, which need descriptors of their own, failed it).
  CHECK_THAT(server.stderr_text(), !Catch::Contains("Too many open files"));
  CHECK(server.stop(SIGTERM) == 0);
}

TEST_CASE("the log records the start, joins, leaves, refusals and the stop", "[log]") {
  const fs::path dir = fresh_dir("log");
  ServerProcess server(dir / "run.db", {"--set", "server.max_connections=2"});
  {
    Client w(server.port(), "/ws?workerId=LOGGED");
    REQUIRE(w.until("welcome") != nullptr);
    net::io_context ioc;
    tcp::socket extra(ioc);
    extra.connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), server.port()));
    // The third connection, once the second is accepted and counted.
    CHECK(crowddrone::test::eventually([&] { return status_of(get(server.port(), "/")) == 503; },
                                       10s, 50ms));
    w.ws.close(websocket::close_code::normal);
  }
  // The worker's leave is through (so that it is logged) before the stop.
  REQUIRE(crowddrone::test::eventually(
      [&] {
        const std::string body = body_of(get(server.port(), "/api/health"));
        return !body.empty() && nlohmann::json::parse(body)["workers"] == 0;
      },
      10s));
  CHECK(server.stop(SIGTERM) == 0);
  const std::string log = server.stderr_text();
  INFO(log);
  for (const char* line :
       {"serving figure-of-eight with borda on 127.0.0.1:", "join: member 0 (LOGGED)",
        "leave: member 0", "refused a client", "signal 15: stopping", "serve: stopped;"})
    CHECK_THAT(log, Catch::Contains(line));
  // Every line has a timestamp and a level.
  std::istringstream lines(log);
  std::string l;
  int n = 0;
  while (std::getline(lines, l)) {
    if (l.empty()) continue;
    ++n;
    CHECK(std::regex_search(
        l,
        std::regex(
            R"(^\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{3} (trace|debug|info|warning|error|critical))")));
  }
  CHECK(n >= 6);
}

TEST_CASE("a database deleted mid-run is reported, not silently lost", "[store]") {
  const fs::path dir = fresh_dir("deleted");
  const fs::path db = dir / "run.db";
  ServerProcess server(db, {"--bots", "optimal:3"});
  // Under way: the log holds a second of the run.
  REQUIRE(crowddrone::test::eventually(
      [&] { return Db(db).scalar("SELECT IFNULL(MAX(t), 0) FROM trajectory") > 1.0; }, 20s));
  CHECK_THAT(get(server.port(), "/api/health"), Catch::Contains("\"status\":\"ok\""));
  fs::remove(db);  // an operator's mistake, a cleanup script...
  bool degraded = false;
  for (int i = 0; i < 50 && !degraded; ++i) {
    std::this_thread::sleep_for(100ms);
    degraded =
        get(server.port(), "/api/health").find("\"status\":\"degraded\"") != std::string::npos;
  }
  CHECK(degraded);
  // The control loop looks at the store once a second, and logs what it found.
  REQUIRE(eventually([&] { return server.stderr_text().find("rows lost") != std::string::npos; }));
  CHECK(server.stop(SIGTERM) != 0);  // rows were lost: the exit status says so
  const std::string log = server.stderr_text();
  INFO(log);
  CHECK_THAT(log, Catch::Contains("was deleted"));
  CHECK_THAT(log, Catch::Contains("rows lost"));
  CHECK_THAT(log, Catch::Contains("dropped"));
  CHECK_FALSE(log.find(" 0 dropped") != std::string::npos);
  // The file at the path is a log again, with its run and what came after.
  REQUIRE(fs::exists(db));
  Db reopened(db);
  CHECK(reopened.scalar("SELECT count(*) FROM runs") == 1);
  CHECK(reopened.scalar("SELECT count(*) FROM trajectory") > 0);
}
