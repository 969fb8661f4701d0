// Adversarial probes of a running `crowddrone serve`, run by hand (against the
// connection budgets): an attacker from one loopback address (--from, 127.0.0.2 by
// default: any 127/8 address is this machine) and, beside it, an honest
// client from 127.0.0.1 whose experience is what the probe reports.
//   probe --port P --attack slowloris --count 3200 --duration 20
//     connections that send a header a byte a second and reconnect when
//     closed; the honest client GETs / and /api/health every 100 ms
//   probe --port P --attack idle-ws --count 3000
//     WebSockets that never send; the honest client is a worker
//   probe --port P --attack viewers --count 2000
//     MJPEG viewers that read every frame; the honest client is a worker
//   probe --port P --attack bad-json --count 10
//     sockets sending invalid JSON as fast as they can; the honest client is a worker
// The honest worker votes every 200 ms and reports the vote -> vote_ack round
// trip (p50/p99) and the states it got per second; the honest HTTP client
// reports the answers by status. One JSON line on standard output.
#include <algorithm>
#include <atomic>
#include <boost/asio.hpp>
#include <boost/beast.hpp>
#include <cstdio>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace net = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
using tcp = net::ip::tcp;
using net::awaitable;
using net::use_awaitable;
using Clock = std::chrono::steady_clock;

namespace {

struct Options {
  unsigned short port = 8080;
  std::string attack = "slowloris", from = "127.0.0.2";
  int count = 100;
  double duration_s = 20;
};

struct Report {
  std::atomic<long> attack_open{0}, attack_connects{0}, attack_refused{0}, attack_sent{0};
  std::mutex mutex;
  std::vector<double> rtt_ms;
  long states = 0, honest_failures = 0;
  std::map<std::string, std::map<int, long>> http_status;  // target -> status -> count
  std::vector<double> http_ms;
  // An attacking connection, counted while it is open.
  struct Open {
    explicit Open(Report& report) : r(report) {
      r.attack_connects++;
      r.attack_open++;
    }
    ~Open() { r.attack_open--; }
    Open(const Open&) = delete;
    Open& operator=(const Open&) = delete;
    Report& r;
  };
};

Clock::time_point deadline(const Options& o) {
  return Clock::now() +
         std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(o.duration_s));
}

awaitable<tcp::socket> connect_from(const Options& o, const std::string& from) {
  tcp::socket s(co_await net::this_coro::executor);
  s.open(tcp::v4());
  s.bind(tcp::endpoint(net::ip::make_address(from), 0));
  co_await s.async_connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), o.port),
                           use_awaitable);
  co_return s;
}

awaitable<void> pause(double seconds) {
  net::steady_timer t(co_await net::this_coro::executor);
  t.expires_after(
      std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(seconds)));
  co_await t.async_wait(use_awaitable);
}

// One slowloris connection, reconnecting until the end.
awaitable<void> slowloris(const Options& o, Report& r, Clock::time_point end) {
  while (Clock::now() < end) {
    try {
      tcp::socket s = co_await connect_from(o, o.from);
      const Report::Open open(r);
      const std::string start = "GET / HTTP/1.1\r\nHost: x\r\n";
      co_await net::async_write(s, net::buffer(start), use_awaitable);
      while (Clock::now() < end) {
        co_await pause(1.0);
        co_await net::async_write(s, net::buffer("X", 1), use_awaitable);
        r.attack_sent++;
      }
    } catch (...) {
      r.attack_refused++;
    }
    co_await pause(0.05);  // (not in the handler: no co_await there)
  }
}

// A WebSocket that never sends (idle-ws), or sends bad JSON flat out
// (bad-json); it reads whatever it is sent.
awaitable<void> attack_ws(const Options& o, Report& r, Clock::time_point end, bool bad) {
  using Ws = websocket::stream<beast::tcp_stream>;
  try {
    // Shared with the reader, which may outlive this frame.
    auto ws = std::make_shared<Ws>(co_await connect_from(o, o.from));
    co_await ws->async_handshake("127.0.0.1", "/ws", use_awaitable);
    const Report::Open open(r);
    if (bad) {
      net::co_spawn(
          co_await net::this_coro::executor,
          [](std::shared_ptr<Ws> w, Clock::time_point e) -> awaitable<void> {
            beast::flat_buffer b;
            try {
              while (Clock::now() < e) {
                b.clear();
                co_await w->async_read(b, use_awaitable);
              }
            } catch (...) {
            }
          }(ws, end),
          net::detached);
      while (Clock::now() < end) {
        co_await ws->async_write(net::buffer(std::string("{not json")), use_awaitable);
        r.attack_sent++;
      }
    } else {
      beast::flat_buffer b;
      while (Clock::now() < end) {
        b.clear();
        co_await ws->async_read(b, use_awaitable);
      }
    }
  } catch (...) {
    r.attack_refused++;
  }
}

awaitable<void> attack_viewer(const Options& o, Report& r, Clock::time_point end) {
  try {
    tcp::socket s = co_await connect_from(o, o.from);
    const std::string req = "GET /stream.mjpg HTTP/1.1\r\nHost: x\r\n\r\n";
    co_await net::async_write(s, net::buffer(req), use_awaitable);
    const Report::Open open(r);
    std::vector<char> buf(256 * 1024);
    while (Clock::now() < end) co_await s.async_read_some(net::buffer(buf), use_awaitable);
  } catch (...) {
    r.attack_refused++;
  }
}

// The honest worker: votes every 200 ms and times each vote_ack.
awaitable<void> honest_worker(const Options& o, Report& r, Clock::time_point end) {
  // The socket and the send times, shared by the reader (this frame) and the
  // writer; one thread runs both.
  struct Shared {
    explicit Shared(tcp::socket s) : ws(std::move(s)) {}
    websocket::stream<beast::tcp_stream> ws;
    std::vector<Clock::time_point> sent;
  };
  try {
    auto sh = std::make_shared<Shared>(co_await connect_from(o, "127.0.0.1"));
    beast::get_lowest_layer(sh->ws).expires_after(std::chrono::seconds(10));
    co_await sh->ws.async_handshake("127.0.0.1", "/ws?workerId=HONEST", use_awaitable);
    beast::get_lowest_layer(sh->ws).expires_never();
    std::size_t acked = 0;
    net::co_spawn(
        co_await net::this_coro::executor,
        [](std::shared_ptr<Shared> w, Clock::time_point e) -> awaitable<void> {
          try {
            while (Clock::now() < e) {
              co_await pause(0.2);
              w->sent.push_back(Clock::now());
              co_await w->ws.async_write(
                  net::buffer(std::string(R"({"type":"vote","action":"left"})")), use_awaitable);
            }
          } catch (...) {
          }
        }(sh, end),
        net::detached);
    beast::flat_buffer b;
    while (Clock::now() < end) {
      b.clear();
      beast::get_lowest_layer(sh->ws).expires_after(std::chrono::seconds(10));
      co_await sh->ws.async_read(b, use_awaitable);
      const std::string m = beast::buffers_to_string(b.data());
      std::lock_guard lock(r.mutex);
      if (m.find("\"vote_ack\"") != std::string::npos && acked < sh->sent.size())
        r.rtt_ms.push_back(
            std::chrono::duration<double, std::milli>(Clock::now() - sh->sent[acked++]).count());
      if (m.find("\"state\"") != std::string::npos) r.states++;
    }
  } catch (...) {
    std::lock_guard lock(r.mutex);
    r.honest_failures++;
  }
}

// The honest HTTP client: / and /api/health in turn, every 100 ms.
awaitable<void> honest_http(const Options& o, Report& r, Clock::time_point end) {
  for (int i = 0; Clock::now() < end; ++i) {
    const std::string target = i % 2 == 0 ? "/" : "/api/health";
    const auto t0 = Clock::now();
    int status = 0;
    try {
      beast::tcp_stream s(co_await connect_from(o, "127.0.0.1"));
      s.expires_after(std::chrono::seconds(5));
      http::request<http::empty_body> req{http::verb::get, target, 11};
      req.set(http::field::host, "127.0.0.1");
      req.keep_alive(false);
      co_await http::async_write(s, req, use_awaitable);
      beast::flat_buffer b;
      http::response<http::string_body> res;
      co_await http::async_read(s, b, res, use_awaitable);
      status = static_cast<int>(res.result_int());
    } catch (...) {
      status = 0;  // refused, reset or timed out
    }
    {
      std::lock_guard lock(r.mutex);
      r.http_status[target][status]++;
      r.http_ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
    }
    co_await pause(0.1);
  }
}

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return -1;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<std::size_t>(p * static_cast<double>(v.size())))];
}

}  // namespace

int main(int argc, char** argv) {
  Options o;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string k = argv[i], v = argv[i + 1];
    if (k == "--port")
      o.port = static_cast<unsigned short>(std::stoi(v));
    else if (k == "--attack")
      o.attack = v;
    else if (k == "--from")
      o.from = v;
    else if (k == "--count")
      o.count = std::stoi(v);
    else if (k == "--duration")
      o.duration_s = std::stod(v);
    else {
      std::fprintf(stderr, "unknown option %s\n", argv[i]);
      return 2;
    }
  }
  if (o.attack != "slowloris" && o.attack != "idle-ws" && o.attack != "viewers" &&
      o.attack != "bad-json") {
    std::fprintf(stderr, "--attack: slowloris, idle-ws, viewers or bad-json\n");
    return 2;
  }
  Report r;  // before the io_contexts: their frames, destroyed with them, count into it
  net::io_context attacker, honest;
  // The attack ramps up for 2 s before the honest client starts.
  const auto end = deadline(o);
  for (int i = 0; i < o.count; ++i) {
    auto ex = net::make_strand(attacker);
    if (o.attack == "slowloris")
      net::co_spawn(ex, slowloris(o, r, end), net::detached);
    else if (o.attack == "viewers")
      net::co_spawn(ex, attack_viewer(o, r, end), net::detached);
    else
      net::co_spawn(ex, attack_ws(o, r, end, o.attack == "bad-json"), net::detached);
  }
  std::thread attack_thread([&] { attacker.run(); });
  std::this_thread::sleep_for(std::chrono::seconds(2));
  const long open_at_start = r.attack_open.load();
  if (o.attack == "slowloris")
    net::co_spawn(honest, honest_http(o, r, end), net::detached);
  else
    net::co_spawn(honest, honest_worker(o, r, end), net::detached);
  honest.run();
  attacker.stop();
  attack_thread.join();
  std::string statuses;
  for (const auto& [target, counts] : r.http_status) {
    statuses += (statuses.empty() ? "" : ", ") + std::string("\"") + target + "\": {";
    bool first = true;
    for (const auto& [status, n] : counts) {
      statuses += (first ? "\"" : ", \"") + std::to_string(status) + "\": " + std::to_string(n);
      first = false;
    }
    statuses += "}";
  }
  const double honest_s = std::max(0.1, o.duration_s - 2);
  std::printf(
      "{\"attack\": \"%s\", \"count\": %d, \"attack_open_after_2s\": %ld, \"attack_connects\": "
      "%ld, \"attack_refused\": %ld, \"attack_sent\": %ld, \"honest\": {\"vote_ack_ms\": "
      "{\"p50\": %.2f, \"p99\": %.2f, \"n\": %zu}, \"states_per_s\": %.2f, \"failures\": %ld, "
      "\"http\": {%s}, \"http_ms\": {\"p50\": %.2f, \"p99\": %.2f}}}\n",
      o.attack.c_str(), o.count, open_at_start, r.attack_connects.load(), r.attack_refused.load(),
      r.attack_sent.load(), percentile(r.rtt_ms, 0.5), percentile(r.rtt_ms, 0.99), r.rtt_ms.size(),
      static_cast<double>(r.states) / honest_s, r.honest_failures, statuses.c_str(),
      percentile(r.http_ms, 0.5), percentile(r.http_ms, 0.99));
  return 0;
}
