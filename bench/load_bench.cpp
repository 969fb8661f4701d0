// Load generator for a running `crowddrone serve`: N WebSocket workers, each
// voting about every 1.5 s (U(0.75, 2.25) s) and reading every message, M
// MJPEG viewers reading every frame, and D admin dashboards (/ws/admin, with
// --admin-token) reading every live message. Reports what the clients saw as
// one JSON line; the server-side figures (vote-to-decision latency, CPU, RSS)
// and the targets come from scripts/load-bench.
//   load_bench --port P --workers 2000 --viewers 300 --duration 30 [--threads 2]
//              [--admins 2 --admin-token T] [--host 127.0.0.1]
//
// Per vote (steady_clock, taken just before the write), two delays:
//   ack_ms            vote -> its vote_ack (acks come in order on one socket: a
//                     FIFO of send times per worker, matched by action);
//   vote_to_state_ms  vote -> the first message (a state from an older server,
//                     a "you" from a newer one) with "last_vote":"<that action>".
// Each vote's action differs from the worker's previous one and from the
// last_vote it saw last, so a stale state cannot match; the mix stays close to
// the old one (forward about 43%, each other about 19%). A vote whose state
// never shows (the next vote or the end came first) counts with its age then,
// a lower bound, and in "unresolved"; a vote never acknowledged in "unmatched".
// Percentiles are exact (nearest rank) over the samples of all workers.
// states_per_worker_per_s and you_per_worker_per_s count what arrives within
// each worker's own --duration from its handshake on (a worker that never
// connects counts zero), so a 10 Hz state gives 10.
//
// Cheap on purpose: no JSON parsing, only a look at the "type" and substring
// checks. --threads N runs N io_context threads; every client is on its own
// strand and keeps its figures in its own slot, merged after the run (no lock,
// no shared counter on the hot path). generator_cpu_pct is this process's
// user+sys CPU (getrusage) over its wall time, in % of one core: near 100% per
// thread, the generator is the limit and the figures are a lower bound.
// generator_lag_ms is how late a 10-ms timer fires on the same io_context:
// the share of each measured delay that is the generator's own queueing.
#include <sys/resource.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <boost/asio.hpp>
#include <boost/beast.hpp>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <memory>
#include <random>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

namespace net = boost::asio;
namespace beast = boost::beast;
namespace websocket = beast::websocket;
using tcp = net::ip::tcp;
using net::awaitable;
using net::use_awaitable;
using Clock = std::chrono::steady_clock;

namespace {

// The actions, and the weights a vote is drawn with among those allowed.
constexpr std::array<std::string_view, 4> kActions = {"forward", "left", "right", "backward"};
constexpr std::array<unsigned, 4> kWeights = {6, 1, 1, 1};

Clock::duration seconds(double s) {
  return std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(s));
}

std::uint32_t micros(Clock::duration d) {
  const auto us = std::chrono::duration_cast<std::chrono::microseconds>(d).count();
  return us < 0 ? 0U : static_cast<std::uint32_t>(std::min<long long>(us, UINT32_MAX));
}

double since(Clock::time_point t0, Clock::time_point t1) {
  return std::chrono::duration<double>(t1 - t0).count();
}

std::size_t find(std::string_view hay, std::string_view needle) {
  const void* p = memmem(hay.data(), hay.size(), needle.data(), needle.size());
  return p == nullptr ? std::string_view::npos
                      : static_cast<std::size_t>(static_cast<const char*>(p) - hay.data());
}

// The value of "type" ("state", "you", ...): the server writes it first.
std::string_view type_of(std::string_view m) {
  constexpr std::string_view key = R"("type":")";
  std::size_t p = m.starts_with(R"({"type":")") ? 1 : find(m, key);
  if (p == std::string_view::npos) return {};
  p += key.size();
  const std::size_t q = m.find('"', p);
  return q == std::string_view::npos ? std::string_view{} : m.substr(p, q - p);
}

// The action index of the string value after `key` (e.g. "action":"left"):
// -1 for null or an unknown value, -2 when the key is absent.
int action_after(std::string_view m, std::string_view key) {
  const std::size_t p = find(m, key);
  if (p == std::string_view::npos) return -2;
  const std::string_view rest = m.substr(p + key.size());
  if (!rest.starts_with('"')) return -1;
  for (std::size_t i = 0; i < kActions.size(); ++i) {
    const std::string_view a = kActions[i];
    if (rest.size() > a.size() + 1 && rest.compare(1, a.size(), a) == 0 &&
        rest[a.size() + 1] == '"')
      return static_cast<int>(i);
  }
  return -1;
}

// One worker's figures; touched only on its strand, summed after the run.
struct WorkerStats {
  long votes = 0, acks = 0, states = 0, yous = 0, errors = 0;
  long unmatched_acks = 0, unresolved_states = 0;
  std::vector<std::uint32_t> ack_us, state_us;
};

struct ViewerStats {
  long frames = 0, bytes = 0;
};

struct Totals {  // rare events only
  std::atomic<long> connected{0}, failed{0};
  std::atomic<long> admin_messages{0}, admin_bytes{0};
};

// A worker's connection and its votes in flight, shared by its voter and its
// reader (the reader may outlive the voter by one completion).
struct WorkerConn {
  struct Sent {
    int action;
    Clock::time_point at;
  };
  explicit WorkerConn(const net::any_io_executor& ex) : ws(ex) {}

  websocket::stream<beast::tcp_stream> ws;
  Clock::time_point end = Clock::time_point::max();  // states and yous are counted until then
  bool done = false;                                 // finish() was called
  std::array<Sent, 16> unacked{};                    // a ring, oldest at head
  std::size_t head = 0, count = 0;
  int awaited = -1;  // the action whose last_vote is awaited (-1: none)
  Clock::time_point awaited_at;
  int seen = -1;       // the last_vote last seen (-1: none or null)
  int last_sent = -1;  // the previous vote's action

  void sent(int action, Clock::time_point at, WorkerStats& s) {
    if (count == unacked.size()) {  // the oldest will not be acknowledged any more
      head = (head + 1) % unacked.size();
      --count;
      ++s.unmatched_acks;
    }
    unacked[(head + count) % unacked.size()] = {action, at};
    ++count;
    give_up_state(at, s);
    if (action != last_sent) {
      awaited = action;
      awaited_at = at;
    }
    last_sent = action;
  }

  // An ack answers the oldest vote of its action; older ones without an ack are unmatched.
  void acked(int action, Clock::time_point now, WorkerStats& s) {
    for (std::size_t i = 0; i < count; ++i) {
      const Sent& v = unacked[(head + i) % unacked.size()];
      if (v.action != action) continue;
      s.ack_us.push_back(micros(now - v.at));
      s.unmatched_acks += static_cast<long>(i);
      head = (head + i + 1) % unacked.size();
      count -= i + 1;
      return;
    }
  }

  void saw_last_vote(int action, Clock::time_point now, WorkerStats& s) {
    seen = action;
    if (awaited >= 0 && action == awaited) {
      s.state_us.push_back(micros(now - awaited_at));
      awaited = -1;
    }
  }

  // The awaited state never showed: its age now, a lower bound.
  void give_up_state(Clock::time_point now, WorkerStats& s) {
    if (awaited < 0) return;
    s.state_us.push_back(micros(now - awaited_at));
    ++s.unresolved_states;
    awaited = -1;
  }

  void finish(Clock::time_point now, WorkerStats& s) {
    give_up_state(now, s);
    s.unmatched_acks += static_cast<long>(count);
    count = 0;
  }
};

void on_worker_message(WorkerConn& c, WorkerStats& s, std::string_view m, Clock::time_point now) {
  const std::string_view type = type_of(m);
  if (type == "vote_ack") {
    ++s.acks;
    const int a = action_after(m, R"("action":)");
    if (a >= 0) c.acked(a, now, s);
    return;
  }
  if (type == "state") {
    if (now < c.end) ++s.states;
  } else if (type == "you") {
    if (now < c.end) ++s.yous;
  } else if (type == "error") {
    ++s.errors;
  }
  if (type == "pong") return;
  const int lv = action_after(m, R"("last_vote":)");
  if (lv != -2) c.saw_last_vote(lv, now, s);
}

awaitable<void> read_worker(std::shared_ptr<WorkerConn> c, WorkerStats& s) {
  beast::flat_buffer buf;
  try {
    for (;;) {  // until the close (or an error) ends the read
      buf.clear();
      co_await c->ws.async_read(buf, use_awaitable);
      const auto now = Clock::now();
      const auto* p = static_cast<const char*>(buf.data().data());
      on_worker_message(*c, s, std::string_view(p, buf.size()), now);
    }
  } catch (...) {
  }
}

// Among the actions other than the previous vote's and the last_vote last
// seen, one drawn with kWeights.
int next_action(const WorkerConn& c, std::mt19937& rng) {
  unsigned total = 0;
  for (std::size_t i = 0; i < kActions.size(); ++i)
    if (static_cast<int>(i) != c.last_sent && static_cast<int>(i) != c.seen) total += kWeights[i];
  unsigned r = static_cast<unsigned>(rng() % total);
  for (std::size_t i = 0; i < kActions.size(); ++i) {
    if (static_cast<int>(i) == c.last_sent || static_cast<int>(i) == c.seen) continue;
    if (r < kWeights[i]) return static_cast<int>(i);
    r -= kWeights[i];
  }
  return 0;
}

awaitable<void> worker(tcp::endpoint ep, int id, double duration_s, Totals& t, WorkerStats& s) {
  auto ex = co_await net::this_coro::executor;  // this worker's strand
  auto c = std::make_shared<WorkerConn>(ex);
  bool connected = false;
  try {
    co_await beast::get_lowest_layer(c->ws).async_connect(ep, use_awaitable);
    co_await c->ws.async_handshake("127.0.0.1", "/ws?workerId=load-" + std::to_string(id),
                                   use_awaitable);
    t.connected++;
    connected = true;
    std::mt19937 rng(static_cast<unsigned>(id));
    // Its own --duration from its handshake on; the last vote has 0.75 s or
    // more to show before the close.
    const auto end = Clock::now() + seconds(duration_s);
    c->end = end;
    // The reader runs beside the voter on the same strand.
    net::co_spawn(ex, read_worker(c, s), net::detached);
    net::steady_timer timer(ex);
    // Start at a random phase so that the crowd does not vote in lockstep.
    timer.expires_after(std::chrono::milliseconds(rng() % 1500));
    co_await timer.async_wait(use_awaitable);
    std::string msg;
    while (Clock::now() < end) {
      const int a = next_action(*c, rng);
      msg = R"({"type":"vote","action":")";
      msg += kActions[static_cast<std::size_t>(a)];
      msg += "\"}";
      c->sent(a, Clock::now(), s);
      co_await c->ws.async_write(net::buffer(msg), use_awaitable);
      ++s.votes;
      timer.expires_after(std::chrono::milliseconds(750 + rng() % 1500));
      co_await timer.async_wait(use_awaitable);
    }
    c->done = true;
    c->finish(Clock::now(), s);
    co_await c->ws.async_close(websocket::close_code::normal, use_awaitable);
  } catch (...) {
    t.failed++;
    if (connected && !c->done) {
      c->done = true;
      c->finish(Clock::now(), s);
    }
  }
}

// How late a 10-ms timer fires on the generator's io_context: what the
// generator itself adds to each delay it measures (a completion queued behind
// the others, e.g. behind a burst of states to every worker).
awaitable<void> lag_probe(double duration_s, std::vector<std::uint32_t>& lag_us) {
  net::steady_timer timer(co_await net::this_coro::executor);
  const auto end = Clock::now() + seconds(duration_s);
  while (Clock::now() < end) {
    const auto due = Clock::now() + std::chrono::milliseconds(10);
    timer.expires_at(due);
    co_await timer.async_wait(use_awaitable);
    lag_us.push_back(micros(Clock::now() - due));
  }
}

constexpr std::string_view kMarker = "--frame\r\n";

awaitable<void> viewer(tcp::endpoint ep, double duration_s, Totals& t, ViewerStats& v) {
  try {
    beast::tcp_stream s(co_await net::this_coro::executor);
    co_await s.async_connect(ep, use_awaitable);
    const std::string req = "GET /stream.mjpg HTTP/1.1\r\nHost: x\r\n\r\n";
    co_await net::async_write(s, net::buffer(req), use_awaitable);
    t.connected++;
    std::vector<char> buf(std::size_t{256} * 1024);
    const auto end = Clock::now() + seconds(duration_s);
    // The last 8 bytes before this read: a 9-byte marker split across two
    // reads is found once (it starts in the tail), and one found before is
    // never found again (8 bytes cannot hold one). The read is searched in
    // place, not copied.
    std::array<char, 2 * (kMarker.size() - 1)> edge{};
    std::size_t tail = 0;
    while (Clock::now() < end) {
      const std::size_t n = co_await s.async_read_some(net::buffer(buf), use_awaitable);
      v.bytes += static_cast<long>(n);
      const std::string_view got(buf.data(), n);
      const std::size_t head = std::min(n, kMarker.size() - 1);
      std::memcpy(edge.data() + tail, got.data(), head);
      const std::string_view across(edge.data(), tail + head);
      for (std::size_t p = across.find(kMarker); p != std::string_view::npos && p < tail;
           p = across.find(kMarker, p + 1))
        ++v.frames;
      for (std::size_t p = find(got, kMarker); p != std::string_view::npos;) {
        ++v.frames;
        const std::size_t q = find(got.substr(p + 1), kMarker);
        p = q == std::string_view::npos ? q : p + 1 + q;
      }
      // The new tail: the last 8 bytes of tail + read.
      if (n >= kMarker.size() - 1) {
        tail = kMarker.size() - 1;
        std::memcpy(edge.data(), got.data() + n - tail, tail);
      } else {
        const std::size_t keep = std::min(tail + n, kMarker.size() - 1);
        std::memmove(edge.data(), edge.data() + tail + n - keep, keep);
        tail = keep;
      }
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
    const auto end = Clock::now() + seconds(duration_s);
    beast::flat_buffer buf;
    while (Clock::now() < end) {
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

// {"p50": .., "p95": .., "p99": .., "max": .., "samples": ..[, "<extra>": n]}, in
// ms, nearest rank.
std::string summary(std::vector<std::uint32_t>& us, const char* extra = nullptr, long n = 0) {
  const auto rank = [&](double q) -> double {
    if (us.empty()) return 0;
    auto k = static_cast<std::size_t>(std::ceil(q * static_cast<double>(us.size())));
    k = std::clamp<std::size_t>(k, 1, us.size()) - 1;
    std::nth_element(us.begin(), us.begin() + static_cast<std::ptrdiff_t>(k), us.end());
    return us[k] / 1000.0;
  };
  const double p50 = rank(0.50), p95 = rank(0.95), p99 = rank(0.99);
  const double max = us.empty() ? 0 : *std::max_element(us.begin(), us.end()) / 1000.0;
  char out[200];
  std::snprintf(out, sizeof out,
                "{\"p50\": %.3f, \"p95\": %.3f, \"p99\": %.3f, \"max\": %.3f, \"samples\": %zu",
                p50, p95, p99, max, us.size());
  std::string j = out;
  if (extra != nullptr) {
    std::snprintf(out, sizeof out, ", \"%s\": %ld", extra, n);
    j += out;
  }
  return j + "}";
}

double cpu_seconds() {
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  const auto tv = [](const timeval& v) { return static_cast<double>(v.tv_sec) + v.tv_usec / 1e6; };
  return tv(ru.ru_utime) + tv(ru.ru_stime);
}

}  // namespace

int main(int argc, char** argv) {
  int port = 8080, workers = 100, viewers = 10, threads = 1, admins = 0;
  double duration = 20;
  std::string admin_token, host = "127.0.0.1";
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
      threads = std::max(1, std::atoi(argv[i + 1]));
    else if (k == "--admins")
      admins = std::atoi(argv[i + 1]);
    else if (k == "--admin-token")
      admin_token = argv[i + 1];
    else if (k == "--host")
      host = argv[i + 1];
    else {
      std::fprintf(stderr, "unknown option %s\n", argv[i]);
      return 2;
    }
  }
  if (argc % 2 == 0) {
    std::fprintf(stderr, "option %s without a value\n", argv[argc - 1]);
    return 2;
  }
  const auto wall0 = Clock::now();
  const double cpu0 = cpu_seconds();
  net::io_context ioc(threads);
  boost::system::error_code bad_host;
  const net::ip::address address = net::ip::make_address(host, bad_host);
  if (bad_host) {
    std::fprintf(stderr, "--host: not an IP address: %s\n", host.c_str());
    return 2;
  }
  const tcp::endpoint ep(address, static_cast<unsigned short>(port));
  Totals t;
  std::vector<WorkerStats> ws(static_cast<std::size_t>(workers));
  std::vector<ViewerStats> vs(static_cast<std::size_t>(viewers));
  const auto votes_each = static_cast<std::size_t>(duration / 0.75) + 2;
  for (int i = 0; i < workers; ++i) {
    WorkerStats& s = ws[static_cast<std::size_t>(i)];
    s.ack_us.reserve(votes_each);
    s.state_us.reserve(votes_each);
    net::co_spawn(net::make_strand(ioc), worker(ep, i, duration, t, s), net::detached);
  }
  for (int i = 0; i < viewers; ++i)
    net::co_spawn(net::make_strand(ioc), viewer(ep, duration, t, vs[static_cast<std::size_t>(i)]),
                  net::detached);
  for (int i = 0; i < admins; ++i)
    net::co_spawn(net::make_strand(ioc), dashboard(ep, admin_token, duration, t), net::detached);
  std::vector<std::uint32_t> lag_us;
  net::co_spawn(net::make_strand(ioc), lag_probe(duration + 2, lag_us), net::detached);
  std::vector<std::thread> pool;
  for (int i = 1; i < threads; ++i) pool.emplace_back([&] { ioc.run(); });
  ioc.run();
  for (auto& th : pool) th.join();
  const double wall = since(wall0, Clock::now());
  const double cpu_pct = wall > 0 ? (cpu_seconds() - cpu0) / wall * 100 : 0.0;

  WorkerStats all;
  for (WorkerStats& s : ws) {
    all.votes += s.votes;
    all.acks += s.acks;
    all.states += s.states;
    all.yous += s.yous;
    all.errors += s.errors;
    all.unmatched_acks += s.unmatched_acks;
    all.unresolved_states += s.unresolved_states;
    all.ack_us.insert(all.ack_us.end(), s.ack_us.begin(), s.ack_us.end());
    all.state_us.insert(all.state_us.end(), s.state_us.begin(), s.state_us.end());
  }
  long lo = vs.empty() ? 0 : vs[0].frames, hi = 0, sum = 0, bytes = 0;
  for (const ViewerStats& v : vs) {
    lo = std::min(lo, v.frames);
    hi = std::max(hi, v.frames);
    sum += v.frames;
    bytes += v.bytes;
  }
  const double per_worker_s = workers > 0 ? workers * duration : 1.0;
  std::printf(
      "{\"workers\": %d, \"viewers\": %d, \"duration_s\": %.1f, \"connected\": %ld, "
      "\"failed\": %ld, \"votes_sent\": %ld, \"acks\": %ld, \"errors\": %ld, "
      "\"states_per_worker_per_s\": %.2f, \"frames_per_viewer_per_s\": {\"min\": %.2f, "
      "\"mean\": %.2f, \"max\": %.2f}, \"video_MB_per_s\": %.1f, \"admins\": %d, "
      "\"admin_messages_per_s\": %.2f, \"admin_kB_per_s\": %.1f, "
      "\"you_per_worker_per_s\": %.2f, \"ack_ms\": %s, "
      "\"vote_to_state_ms\": %s, \"threads\": %d, "
      "\"generator_cpu_pct\": %.1f, \"generator_lag_ms\": %s, \"wall_s\": %.1f}\n",
      workers, viewers, duration, t.connected.load(), t.failed.load(), all.votes, all.acks,
      all.errors, static_cast<double>(all.states) / per_worker_s,
      static_cast<double>(lo) / duration,
      viewers > 0 ? static_cast<double>(sum) / viewers / duration : 0.0,
      static_cast<double>(hi) / duration, static_cast<double>(bytes) / 1e6 / duration, admins,
      admins > 0 ? static_cast<double>(t.admin_messages.load()) / admins / duration : 0.0,
      admins > 0 ? static_cast<double>(t.admin_bytes.load()) / 1e3 / admins / duration : 0.0,
      static_cast<double>(all.yous) / per_worker_s,
      summary(all.ack_us, "unmatched", all.unmatched_acks).c_str(),
      summary(all.state_us, "unresolved", all.unresolved_states).c_str(), threads, cpu_pct,
      summary(lag_us).c_str(), wall);
  return t.failed.load() == 0 ? 0 : 1;
}
