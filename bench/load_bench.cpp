// Load generator for a running `crowddrone serve`: N WebSocket workers, each
// voting about every 1.5 s (U(0.75, 2.25) s) and reading every state message,
// M MJPEG viewers reading every frame, and D admin dashboards (/ws/admin,
// with --admin-token) reading every live message. Reports what the clients
// saw; the server-side figures (latency, CPU, RSS) come from scripts/load-bench.
//   load_bench --port P --workers 2000 --viewers 300 --duration 30 [--admins 2 --admin-token T]
#include <atomic>
#include <boost/asio.hpp>
#include <boost/beast.hpp>
#include <cstdio>
#include <cstring>
#include <random>
#include <string>
#include <thread>
#include <vector>

namespace net = boost::asio;
namespace beast = boost::beast;
namespace websocket = beast::websocket;
using tcp = net::ip::tcp;
using net::awaitable;
using net::use_awaitable;

namespace {

struct Totals {
  std::atomic<long> connected{0}, failed{0}, votes{0}, acks{0}, states{0}, errors{0};
  std::atomic<long> frames{0}, bytes{0};
  std::atomic<long> admin_messages{0}, admin_bytes{0};
};

awaitable<void> worker(tcp::endpoint ep, int id, double duration_s, Totals& t) {
  try {
    websocket::stream<beast::tcp_stream> ws(co_await net::this_coro::executor);
    co_await beast::get_lowest_layer(ws).async_connect(ep, use_awaitable);
    co_await ws.async_handshake("127.0.0.1", "/ws?workerId=load-" + std::to_string(id),
                                use_awaitable);
    t.connected++;
    std::mt19937 rng(static_cast<unsigned>(id));
    const auto end = std::chrono::steady_clock::now() +
                     std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                         std::chrono::duration<double>(duration_s));
    // The reader runs beside the voter on the same strand.
    bool done = false;
    net::co_spawn(
        co_await net::this_coro::executor,
        [&]() -> awaitable<void> {
          beast::flat_buffer buf;
          try {
            while (!done) {
              buf.clear();
              co_await ws.async_read(buf, use_awaitable);
              const auto* p = static_cast<const char*>(buf.data().data());
              const std::string_view m(p, buf.size());
              if (m.find("\"type\":\"state\"") != std::string_view::npos)
                t.states++;
              else if (m.find("vote_ack") != std::string_view::npos)
                t.acks++;
              else if (m.find("\"error\"") != std::string_view::npos)
                t.errors++;
            }
          } catch (...) {
          }
        },
        net::detached);
    net::steady_timer timer(co_await net::this_coro::executor);
    const char* actions[] = {"forward", "forward", "forward", "left", "right", "backward"};
    // Start at a random phase so that the crowd does not vote in lockstep.
    timer.expires_after(std::chrono::milliseconds(rng() % 1500));
    co_await timer.async_wait(use_awaitable);
    while (std::chrono::steady_clock::now() < end) {
      const std::string msg =
          std::string(R"({"type":"vote","action":")") + actions[rng() % 6] + "\"}";
      co_await ws.async_write(net::buffer(msg), use_awaitable);
      t.votes++;
      timer.expires_after(std::chrono::milliseconds(750 + rng() % 1500));
      co_await timer.async_wait(use_awaitable);
    }
    done = true;
    co_await ws.async_close(websocket::close_code::normal, use_awaitable);
  } catch (...) {
    t.failed++;
  }
}

awaitable<void> viewer(tcp::endpoint ep, double duration_s, Totals& t, long& my_frames) {
  try {
    beast::tcp_stream s(co_await net::this_coro::executor);
    co_await s.async_connect(ep, use_awaitable);
    const std::string req = "GET /stream.mjpg HTTP/1.1\r\nHost: x\r\n\r\n";
    co_await net::async_write(s, net::buffer(req), use_awaitable);
    t.connected++;
    std::vector<char> buf(256 * 1024);
    const auto end = std::chrono::steady_clock::now() +
                     std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                         std::chrono::duration<double>(duration_s));
    // The last 8 bytes of the previous read: a 9-byte marker split across
    // two reads is found once, and one found before is never found again.
    std::string tail;
    while (std::chrono::steady_clock::now() < end) {
      const std::size_t n = co_await s.async_read_some(net::buffer(buf), use_awaitable);
      t.bytes += static_cast<long>(n);
      std::string joined = tail;
      joined.append(buf.data(), n);
      for (std::size_t p = joined.find("--frame\r\n"); p != std::string::npos;
           p = joined.find("--frame\r\n", p + 1)) {
        ++my_frames;
        t.frames++;
      }
      tail = joined.substr(joined.size() > 8 ? joined.size() - 8 : 0);
    }
  } catch (...) {
    t.failed++;
  }
}

// A dashboard: the token, then every message until the end.
awaitable<void> dashboard(tcp::endpoint ep, std::string token, double duration_s, Totals& t) {
  try {
    websocket::stream<beast::tcp_stream> ws(co_await net::this_coro::executor);
    co_await beast::get_lowest_layer(ws).async_connect(ep, use_awaitable);
    co_await ws.async_handshake("127.0.0.1", "/ws/admin", use_awaitable);
    const std::string auth = R"({"type":"auth","token":")" + token + "\"}";
    co_await ws.async_write(net::buffer(auth), use_awaitable);
    t.connected++;
    const auto end = std::chrono::steady_clock::now() +
                     std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                         std::chrono::duration<double>(duration_s));
    beast::flat_buffer buf;
    while (std::chrono::steady_clock::now() < end) {
      buf.clear();
      beast::get_lowest_layer(ws).expires_after(std::chrono::seconds(5));
      co_await ws.async_read(buf, use_awaitable);
      t.admin_messages++;
      t.admin_bytes += static_cast<long>(buf.size());
    }
    beast::get_lowest_layer(ws).expires_never();
    co_await ws.async_close(websocket::close_code::normal, use_awaitable);
  } catch (...) {
    t.failed++;
  }
}

}  // namespace

int main(int argc, char** argv) {
  int port = 8080, workers = 100, viewers = 10, threads = 1, admins = 0;
  double duration = 20;
  std::string admin_token;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string k = argv[i];
    if (k == "--port")
      port = std::atoi(argv[i + 1]);
    else if (k == "--workers")
      workers = std::atoi(argv[i + 1]);
    else if (k == "--viewers")
      viewers = std::atoi(argv[i + 1]);
    else if (k == "--duration")
      duration = std::atof(argv[i + 1]);
    else if (k == "--threads")
      threads = std::atoi(argv[i + 1]);
    else if (k == "--admins")
      admins = std::atoi(argv[i + 1]);
    else if (k == "--admin-token")
      admin_token = argv[i + 1];
    else {
      std::fprintf(stderr, "unknown option %s\n", argv[i]);
      return 2;
    }
  }
  net::io_context ioc(threads);
  const tcp::endpoint ep(net::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port));
  Totals t;
  std::vector<long> frames(static_cast<std::size_t>(viewers), 0);
  for (int i = 0; i < workers; ++i)
    net::co_spawn(net::make_strand(ioc), worker(ep, i, duration, t), net::detached);
  for (int i = 0; i < viewers; ++i)
    net::co_spawn(net::make_strand(ioc),
                  viewer(ep, duration, t, frames[static_cast<std::size_t>(i)]), net::detached);
  for (int i = 0; i < admins; ++i)
    net::co_spawn(net::make_strand(ioc), dashboard(ep, admin_token, duration, t), net::detached);
  std::vector<std::thread> pool;
  for (int i = 1; i < threads; ++i) pool.emplace_back([&] { ioc.run(); });
  ioc.run();
  for (auto& th : pool) th.join();
  long lo = frames.empty() ? 0 : frames[0], hi = 0, sum = 0;
  for (long f : frames) {
    lo = std::min(lo, f);
    hi = std::max(hi, f);
    sum += f;
  }
  std::printf(
      "{\"workers\": %d, \"viewers\": %d, \"duration_s\": %.1f, \"connected\": %ld, "
      "\"failed\": %ld, \"votes_sent\": %ld, \"acks\": %ld, \"errors\": %ld, "
      "\"states_per_worker_per_s\": %.2f, \"frames_per_viewer_per_s\": {\"min\": %.2f, "
      "\"mean\": %.2f, \"max\": %.2f}, \"video_MB_per_s\": %.1f, \"admins\": %d, "
      "\"admin_messages_per_s\": %.2f, \"admin_kB_per_s\": %.1f}\n",
      workers, viewers, duration, t.connected.load(), t.failed.load(), t.votes.load(),
      t.acks.load(), t.errors.load(),
      workers > 0 ? static_cast<double>(t.states.load()) / workers / duration : 0.0,
      static_cast<double>(lo) / duration,
      viewers > 0 ? static_cast<double>(sum) / viewers / duration : 0.0,
      static_cast<double>(hi) / duration, static_cast<double>(t.bytes.load()) / 1e6 / duration,
      admins, admins > 0 ? static_cast<double>(t.admin_messages.load()) / admins / duration : 0.0,
      admins > 0 ? static_cast<double>(t.admin_bytes.load()) / 1e3 / admins / duration : 0.0);
  return t.failed.load() == 0 ? 0 : 1;
}
