// Janus as the server runs it: the configuration generated, Debian's janus
// started with it on loopback, its WebSocket API asked (a real client of
// its protocol, Beast) about the mountpoint, and the sender's RTP seen
// arriving there. A second Janus on a taken port is refused with its reason.
#include <boost/asio.hpp>
#include <boost/beast.hpp>
#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>
#include <thread>

#include "server/janus/janus_process.hpp"
#include "server/janus/sender.hpp"
#include "tests/support/bounded.hpp"
#include "tests/support/eventually.hpp"
#include "tests/support/scratch.hpp"

using namespace crowddrone;
using namespace crowddrone::server::janus;
using crowddrone::test::bounded;
using nlohmann::json;
namespace net = boost::asio;
namespace beast = boost::beast;
namespace websocket = beast::websocket;
using namespace std::chrono_literals;

namespace {

// A free TCP or UDP port on loopback (asked of the kernel, then let go).
int free_port(int type) {
  net::io_context ioc;
  if (type == SOCK_STREAM) {
    net::ip::tcp::acceptor a(ioc, {net::ip::make_address("127.0.0.1"), 0});
    return a.local_endpoint().port();
  }
  net::ip::udp::socket s(ioc, {net::ip::make_address("127.0.0.1"), 0});
  return s.local_endpoint().port();
}

// Janus's WebSocket API (subprotocol janus-protocol): one request, its answer.
struct JanusApi {
  net::io_context ioc;
  websocket::stream<beast::tcp_stream> ws{ioc};
  std::uint64_t session = 0, handle = 0;
  int next = 0;

  explicit JanusApi(int port) {
    beast::get_lowest_layer(ws).connect(
        {net::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port)});
    ws.set_option(websocket::stream_base::decorator([](websocket::request_type& r) {
      r.set(beast::http::field::sec_websocket_protocol, "janus-protocol");
    }));
    beast::get_lowest_layer(ws).expires_after(5s);
    if (const auto ec =
            bounded(ioc, [&](auto h) { ws.async_handshake("127.0.0.1", "/", std::move(h)); }))
      throw beast::system_error(ec);
    session = ask({{"janus", "create"}})["data"]["id"];
    handle = ask({{"janus", "attach"}, {"plugin", "janus.plugin.streaming"}})["data"]["id"];
  }
  json ask(json request) {
    const std::string tx = "t" + std::to_string(++next);
    request["transaction"] = tx;
    if (session != 0) request["session_id"] = session;
    if (handle != 0) request["handle_id"] = handle;
    ws.write(net::buffer(request.dump()));
    for (;;) {
      beast::flat_buffer b;
      beast::get_lowest_layer(ws).expires_after(5s);
      if (const auto ec = bounded(ioc, [&](auto h) { ws.async_read(b, std::move(h)); }))
        throw beast::system_error(ec);
      json j = json::parse(beast::buffers_to_string(b.data()));
      if (j.value("transaction", "") == tx && j.value("janus", "") != "ack") return j;
    }
  }
  // Janus's own description of itself: asked outside the session.
  json server_info() {
    const auto s = session, h = handle;
    session = handle = 0;
    json j = ask({{"janus", "info"}});
    session = s;
    handle = h;
    return j;
  }
  // The mountpoint's whole description (its secret shows the ports too).
  json info(int id, const std::string& secret) {
    return ask(
        {{"janus", "message"},
         {"body",
          {{"request", "info"}, {"id", id}, {"secret", secret}}}})["plugindata"]["data"]["info"];
  }
};

sim::Image grey(int w, int h, std::uint8_t v) {
  sim::Image im;
  im.width = w;
  im.height = h;
  im.bgr.assign(static_cast<std::size_t>(w) * h * 3, v);
  return im;
}

}  // namespace

TEST_CASE("janus.event_loops: Janus shares that many media loops among the handles", "[janus]") {
  const int loops = GENERATE(0, 2);
  JanusSettings s;
  s.dir = crowddrone::test::scratch_dir("janus-loops");
  s.ws_port = free_port(SOCK_STREAM);
  s.video_port = free_port(SOCK_DGRAM);
  s.data_port = free_port(SOCK_DGRAM);
  s.event_loops = loops;
  JanusProcess janus(s);
  REQUIRE(janus.running());
  INFO(janus.log_tail());
  JanusApi api(s.ws_port);
  const json info = api.server_info();
  INFO(info.dump());
  REQUIRE(info.contains("static-event-loops"));
  CHECK(info["static-event-loops"] == loops);  // 0: a loop of its own per handle
  CHECK(janus.stop() == 0);
}

TEST_CASE("the generated Janus serves the camera's mountpoint, and our RTP reaches it", "[janus]") {
  JanusSettings s;
  s.dir = crowddrone::test::scratch_dir("janus");
  s.ws_port = free_port(SOCK_STREAM);
  s.video_port = free_port(SOCK_DGRAM);
  s.data_port = free_port(SOCK_DGRAM);
  s.rtp_port_range = "31000-31100";
  JanusProcess janus(s);
  REQUIRE(janus.running());
  INFO(janus.log_tail());
  JanusApi api(s.ws_port);
  json info = api.info(s.mountpoint, janus.settings().admin_key);
  REQUIRE(info.is_object());
  CHECK(info["name"] == "crowddrone");
  REQUIRE(info["media"].size() == 2);
  CHECK(info["media"][0]["type"] == "video");
  CHECK(info["media"][0]["codec"] == "vp8");
  CHECK(info["media"][0]["port"] == s.video_port);
  CHECK(info["media"][1]["type"] == "data");
  CHECK(info["media"][1]["port"] == s.data_port);
  // Only the streaming plugin is loaded: another is not there to attach.
  const json other = api.ask({{"janus", "attach"}, {"plugin", "janus.plugin.echotest"}});
  CHECK(other["janus"] == "error");

  // The sender's frames arrive: the mountpoint's video was fed moments ago.
  SenderSettings ss;
  ss.video_port = s.video_port;
  ss.data_port = s.data_port;
  ss.vp8.width = 320;
  ss.vp8.height = 240;
  Sender sender(ss);
  for (int i = 0; i < 15; ++i) {
    sender.send(grey(320, 240, static_cast<std::uint8_t>(i * 10)),
                std::chrono::duration<double, std::milli>(
                    std::chrono::system_clock::now().time_since_epoch())
                    .count(),
                i + 1);
    std::this_thread::sleep_for(33ms);  // the frame rate's pace
  }
  info = api.info(s.mountpoint, janus.settings().admin_key);
  INFO(info.dump());
  REQUIRE(info["media"][0].contains("age_ms"));
  CHECK(info["media"][0]["age_ms"].get<double>() < 2000);  // fed within the last two seconds
  REQUIRE(info["media"][1].contains("age_ms"));
  CHECK(info["media"][1]["age_ms"].get<double>() < 2000);  // and the frame messages too
  CHECK(sender.stats().frames == 15);
  CHECK(janus.stop() == 0);
  CHECK_FALSE(janus.running());
}

TEST_CASE("a Janus that cannot start says why", "[janus]") {
  JanusSettings s;
  s.dir = crowddrone::test::scratch_dir("janus-taken");
  net::io_context ioc;
  net::ip::tcp::acceptor taken(ioc, {net::ip::make_address("127.0.0.1"), 0});
  s.ws_port = taken.local_endpoint().port();
  CHECK_THROWS_WITH(JanusProcess(s), Catch::Contains("is taken"));
  JanusSettings missing = s;
  missing.ws_port = free_port(SOCK_STREAM);
  missing.binary = "no-such-janus-binary";
  CHECK_THROWS_WITH(JanusProcess(missing), Catch::Contains("cannot start no-such-janus-binary"));
}
