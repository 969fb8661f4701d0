// Boost.Beast sessions as C++20 coroutines. One strand per connection; all
// writes of a connection happen on its strand, one at a time, from a bounded
// outbound queue (state messages: latest wins; video: at most two frames).
#include "server/live/http_server.hpp"

#include <boost/asio.hpp>
#include <boost/beast.hpp>
#include <deque>
#include <iostream>
#include <mutex>
#include <nlohmann/json.hpp>
#include <thread>
#include <vector>

namespace crowddrone::server {

namespace net = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
using tcp = net::ip::tcp;
using net::awaitable;
using net::use_awaitable;

namespace {

// Counts a connection for as long as it lives.
struct ConnectionGuard {
  ServerCounters& c;
  explicit ConnectionGuard(ServerCounters& counters) : c(counters) { c.connections.fetch_add(1); }
  ~ConnectionGuard() { c.connections.fetch_sub(1); }
  ConnectionGuard(const ConnectionGuard&) = delete;
  ConnectionGuard& operator=(const ConnectionGuard&) = delete;
};

// A queue of outgoing messages drained by one writer coroutine on the strand.
// The timer, never expiring, is the writer's condition variable.
template <class Item>
struct Outbox {
  std::deque<Item> items;
  net::steady_timer signal;
  bool closed = false;
  explicit Outbox(const net::any_io_executor& ex) : signal(ex) {
    signal.expires_at(net::steady_timer::time_point::max());
  }
  void push(Item item, std::size_t limit, std::uint64_t* dropped) {
    if (closed) return;
    if (items.size() >= limit) {  // latest wins: drop the oldest
      items.pop_front();
      if (dropped != nullptr) ++*dropped;
    }
    items.push_back(std::move(item));
    signal.cancel();
  }
  awaitable<bool> next(Item& out) {
    while (items.empty() && !closed) {
      boost::system::error_code ec;
      co_await signal.async_wait(net::redirect_error(use_awaitable, ec));
    }
    if (closed) co_return false;
    out = std::move(items.front());
    items.pop_front();
    co_return true;
  }
  void close() {
    closed = true;
    signal.cancel();
  }
};

class WorkerSession;

// Every open worker session, for the state broadcast.
struct Registry {
  std::mutex mutex;
  std::vector<std::weak_ptr<WorkerSession>> sessions;
};

using WsStream = websocket::stream<beast::tcp_stream>;

class WorkerSession : public std::enable_shared_from_this<WorkerSession> {
 public:
  WorkerSession(WsStream ws, LiveRun& run, ServerCounters& counters)
      : ws_(std::move(ws)), outbox_(ws_.get_executor()), run_(run), counters_(counters) {}

  agg::MemberId member() const { return member_; }

  // From any thread: queue a text message for this worker.
  void send(std::shared_ptr<const std::string> msg) {
    net::post(ws_.get_executor(), [self = shared_from_this(), m = std::move(msg)]() mutable {
      self->outbox_.push(std::move(m), 8, nullptr);
    });
  }

  awaitable<void> run(http::request<http::string_body> req, Registry& registry,
                      std::size_t max_frame) {
    ws_.set_option(websocket::stream_base::timeout::suggested(beast::role_type::server));
    ws_.read_message_max(max_frame);
    co_await ws_.async_accept(req, use_awaitable);
    member_ = run_.join(worker_name(req));
    counters_.ws_sessions.fetch_add(1);
    {
      std::lock_guard lock(registry.mutex);
      std::erase_if(registry.sessions, [](const auto& w) { return w.expired(); });
      registry.sessions.push_back(weak_from_this());
    }
    nlohmann::json welcome = {{"type", "welcome"},
                              {"id", member_},
                              {"scenario", run_.scenario().name},
                              {"stream", "/stream.mjpg"}};
    outbox_.push(std::make_shared<const std::string>(welcome.dump()), 8, nullptr);
    net::co_spawn(ws_.get_executor(), write_loop(shared_from_this()), net::detached);
    beast::flat_buffer buffer;
    try {
      for (;;) {
        buffer.clear();
        co_await ws_.async_read(buffer, use_awaitable);
        handle(beast::buffers_to_string(buffer.data()), ws_.got_text());
      }
    } catch (const boost::system::system_error& e) {
      if (e.code() == websocket::error::message_too_big) counters_.oversized.fetch_add(1);
    }
    outbox_.close();
    run_.leave(member_);
    counters_.ws_sessions.fetch_sub(1);
  }

 private:
  static std::string worker_name(const http::request<http::string_body>& req) {
    // MTurk passes ?workerId=...&assignmentId=...; anonymous visitors get a fresh name.
    const std::string target(req.target());
    const auto q = target.find("workerId=");
    if (q != std::string::npos) {
      std::string id = target.substr(q + 9, target.find('&', q) - (q + 9));
      if (!id.empty() && id.size() <= 64) return id;
    }
    static std::atomic<std::uint64_t> anonymous{0};
    return "anonymous-" + std::to_string(anonymous.fetch_add(1) + 1);
  }

  void reply_error(const std::string& code, const std::string& message) {
    counters_.bad_messages.fetch_add(1);
    const nlohmann::json e = {{"type", "error"}, {"code", code}, {"message", message}};
    outbox_.push(std::make_shared<const std::string>(e.dump()), 8, nullptr);
  }

  void handle(const std::string& text, bool is_text) {
    if (!is_text) return reply_error("bad_message", "messages are JSON text");
    const nlohmann::json j = nlohmann::json::parse(text, nullptr, false);
    if (j.is_discarded() || !j.is_object()) return reply_error("bad_json", "not a JSON object");
    const auto type = j.find("type");
    if (type == j.end() || !type->is_string())
      return reply_error("bad_message", "missing field 'type'");
    if (*type == "ping") {
      outbox_.push(std::make_shared<const std::string>(R"({"type":"pong"})"), 8, nullptr);
      return;
    }
    if (*type != "vote")
      return reply_error("unknown_type", "unknown message type '" + type->get<std::string>() +
                                             "' (expected vote or ping)");
    const auto action = j.find("action");
    const std::optional<agg::Action> a = action != j.end() && action->is_string()
                                             ? agg::parse_action(action->get<std::string>())
                                             : std::nullopt;
    if (!a) return reply_error("bad_vote", "action must be forward, backward, left or right");
    switch (run_.vote(member_, *a)) {
      case VoteResult::accepted: {
        told_rate_limited_ = false;
        const nlohmann::json ack = {{"type", "vote_ack"}, {"action", agg::to_string(*a)}};
        outbox_.push(std::make_shared<const std::string>(ack.dump()), 8, nullptr);
        break;
      }
      case VoteResult::rate_limited:
        if (!told_rate_limited_) {  // answered once per flood
          told_rate_limited_ = true;
          reply_error("rate_limited", "too many votes: they are dropped");
        }
        break;
      default: reply_error("not_joined", "this worker is not in the run"); break;
    }
  }

  static awaitable<void> write_loop(std::shared_ptr<WorkerSession> self) {
    std::shared_ptr<const std::string> msg;
    try {
      while (co_await self->outbox_.next(msg)) {
        self->ws_.text(true);
        co_await self->ws_.async_write(net::buffer(*msg), use_awaitable);
      }
    } catch (const boost::system::system_error&) {
    }
  }

  WsStream ws_;
  Outbox<std::shared_ptr<const std::string>> outbox_;
  LiveRun& run_;
  ServerCounters& counters_;
  agg::MemberId member_ = 0;
  bool told_rate_limited_ = false;
};

class Viewer final : public FrameSink, public std::enable_shared_from_this<Viewer> {
 public:
  Viewer(beast::tcp_stream stream, ServerCounters& counters)
      : stream_(std::move(stream)), outbox_(stream_.get_executor()), counters_(counters) {}

  void offer(const Frame& frame) override {
    net::post(stream_.get_executor(), [self = shared_from_this(), frame] {
      std::uint64_t dropped = 0;
      self->outbox_.push(frame, 2, &dropped);
      self->counters_.frames_skipped.fetch_add(dropped);
    });
  }

  awaitable<void> run(FrameHub& hub) {
    static const std::string header =
        "HTTP/1.1 200 OK\r\nContent-Type: multipart/x-mixed-replace; boundary=frame\r\n"
        "Cache-Control: no-cache, no-store\r\nConnection: close\r\n\r\n";
    try {
      stream_.expires_after(std::chrono::seconds(30));
      co_await net::async_write(stream_, net::buffer(header), use_awaitable);
      hub.add(weak_from_this());
      if (Frame first = hub.latest()) outbox_.push(first, 2, nullptr);
      Frame frame;
      while (co_await outbox_.next(frame)) {
        const std::string part = "--frame\r\nContent-Type: image/jpeg\r\nContent-Length: " +
                                 std::to_string(frame->size()) + "\r\n\r\n";
        const std::array<net::const_buffer, 3> parts = {net::buffer(part), net::buffer(*frame),
                                                        net::buffer("\r\n", 2)};
        stream_.expires_after(std::chrono::seconds(30));  // a viewer stalled this long is dropped
        co_await net::async_write(stream_, parts, use_awaitable);
        counters_.frames_sent.fetch_add(1);
      }
    } catch (const boost::system::system_error&) {
    }
    outbox_.close();
  }

 private:
  beast::tcp_stream stream_;
  Outbox<Frame> outbox_;
  ServerCounters& counters_;
};

}  // namespace

struct HttpServer::Impl {
  Config config;
  LiveRun& run;
  FrameHub& frames;
  const Router& router;
  ServerCounters& counters;
  net::io_context ioc;
  tcp::acceptor acceptor;
  Registry registry;

  Impl(const Config& c, LiveRun& r, FrameHub& f, const Router& ro, ServerCounters& co)
      : config(c),
        run(r),
        frames(f),
        router(ro),
        counters(co),
        ioc(c.server.threads),
        acceptor(ioc) {
    boost::system::error_code ec;
    const auto address = net::ip::make_address(c.server.bind, ec);
    if (ec) throw std::runtime_error("server.bind: bad address '" + c.server.bind + "'");
    const tcp::endpoint ep(address, static_cast<unsigned short>(c.server.port));
    acceptor.open(ep.protocol(), ec);
    if (!ec) acceptor.set_option(net::socket_base::reuse_address(true), ec);
    if (!ec) acceptor.bind(ep, ec);
    if (!ec) acceptor.listen(net::socket_base::max_listen_connections, ec);
    if (ec)
      throw std::runtime_error("cannot listen on " + c.server.bind + ":" +
                               std::to_string(c.server.port) + ": " + ec.message());
  }

  awaitable<void> refuse(tcp::socket socket) {
    static const std::string busy =
        "HTTP/1.1 503 Service Unavailable\r\nContent-Type: text/plain\r\nContent-Length: 20\r\n"
        "Retry-After: 5\r\nConnection: close\r\n\r\nserver is at capacity";
    beast::tcp_stream stream(std::move(socket));
    stream.expires_after(std::chrono::seconds(2));
    try {
      co_await net::async_write(stream, net::buffer(busy.data(), busy.size() - 1), use_awaitable);
    } catch (const boost::system::system_error&) {
    }
    boost::system::error_code ec;
    stream.socket().shutdown(tcp::socket::shutdown_send, ec);
  }

  awaitable<void> listen() {
    for (;;) {
      tcp::socket socket = co_await acceptor.async_accept(net::make_strand(ioc), use_awaitable);
      const auto ex = socket.get_executor();
      if (counters.connections.load() >= config.server.max_connections) {
        counters.refused.fetch_add(1);
        net::co_spawn(ex, refuse(std::move(socket)), net::detached);
        continue;
      }
      net::co_spawn(ex, session(std::move(socket)), net::detached);
    }
  }

  awaitable<void> session(tcp::socket socket) {
    ConnectionGuard guard(counters);
    beast::tcp_stream stream(std::move(socket));
    beast::flat_buffer buffer;
    try {
      for (;;) {
        http::request_parser<http::string_body> parser;
        parser.header_limit(8 * 1024);
        parser.body_limit(static_cast<std::uint64_t>(config.server.max_request_body_bytes));
        stream.expires_after(std::chrono::duration_cast<std::chrono::steady_clock::duration>(
            std::chrono::duration<double>(config.server.request_timeout_s)));
        boost::system::error_code read_ec;
        co_await http::async_read(stream, buffer, parser,
                                  net::redirect_error(use_awaitable, read_ec));
        if (read_ec) {
          if (read_ec == beast::error::timeout) counters.timeouts.fetch_add(1);
          if (read_ec == http::error::body_limit || read_ec == http::error::header_limit) {
            http::response<http::string_body> res{http::status::payload_too_large, 11};
            res.set(http::field::content_type, "text/plain");
            res.set(http::field::connection, "close");
            res.body() = "request too large\n";
            res.prepare_payload();
            co_await http::async_write(stream, res, use_awaitable);
          }
          break;
        }
        http::request<http::string_body> req = parser.release();
        const std::string_view target(req.target().data(), req.target().size());
        const std::string_view path = target.substr(0, target.find('?'));
        if (path == "/ws" && websocket::is_upgrade(req)) {
          stream.expires_never();  // the WebSocket's own timeouts take over
          auto ws = std::make_shared<WorkerSession>(WsStream(std::move(stream)), run, counters);
          co_await ws->run(std::move(req), registry,
                           static_cast<std::size_t>(config.server.max_ws_frame_bytes));
          co_return;
        }
        if (path == "/stream.mjpg" && req.method() == http::verb::get) {
          auto viewer = std::make_shared<Viewer>(std::move(stream), counters);
          co_await viewer->run(frames);
          co_return;
        }
        const HttpResponse r =
            router.handle({std::string(req.method_string()), std::string(target)});
        http::response<http::string_body> res{static_cast<http::status>(r.status), req.version()};
        res.set(http::field::server, "crowddrone");
        res.set(http::field::content_type, r.content_type);
        for (const auto& [k, v] : r.headers) res.set(k, v);
        res.keep_alive(req.keep_alive());
        if (req.method() != http::verb::head) res.body() = r.body;
        res.prepare_payload();
        if (req.method() == http::verb::head) res.content_length(r.body.size());
        co_await http::async_write(stream, res, use_awaitable);
        if (!res.keep_alive()) break;
      }
    } catch (const boost::system::system_error&) {
    }
    boost::system::error_code ec;
    stream.socket().shutdown(tcp::socket::shutdown_send, ec);
  }

  // Sends every worker the state at state_hz: the shared part is built once.
  awaitable<void> broadcast() {
    net::steady_timer timer(co_await net::this_coro::executor);
    const auto period = std::chrono::duration_cast<std::chrono::steady_clock::duration>(
        std::chrono::duration<double>(1.0 / config.server.state_hz));
    auto next = std::chrono::steady_clock::now();
    std::vector<std::shared_ptr<WorkerSession>> live;
    for (;;) {
      next += period;
      timer.expires_at(next);
      co_await timer.async_wait(use_awaitable);
      const std::shared_ptr<const LiveState> st = run.state();
      live.clear();
      {
        std::lock_guard lock(registry.mutex);
        for (const auto& w : registry.sessions)
          if (auto s = w.lock()) live.push_back(std::move(s));
      }
      for (const auto& s : live) {
        const agg::MemberId id = s->member();
        auto m = st->members.find(id);
        std::string you = "{\"id\":" + std::to_string(id) + ",\"last_vote\":";
        if (m != st->members.end() && m->second.last_vote)
          you += "\"" + std::string(agg::to_string(*m->second.last_vote)) + "\"";
        else
          you += "null";
        char weight[48];
        std::snprintf(weight, sizeof weight, ",\"weight\":%.4f",
                      m != st->members.end() ? m->second.weight : 0.0);
        you += weight;
        you += ",\"leader\":";
        you += st->leader == id ? "true" : "false";
        you += "}}";
        s->send(std::make_shared<const std::string>(st->common_json + you));
      }
    }
  }
};

HttpServer::HttpServer(const Config& config, LiveRun& run, FrameHub& frames, const Router& router,
                       ServerCounters& counters)
    : impl_(std::make_unique<Impl>(config, run, frames, router, counters)) {}

HttpServer::~HttpServer() { stop(); }

unsigned short HttpServer::port() const { return impl_->acceptor.local_endpoint().port(); }

void HttpServer::run(bool handle_signals) {
  Impl& s = *impl_;
  net::co_spawn(s.ioc, s.listen(), net::detached);
  net::co_spawn(net::make_strand(s.ioc), s.broadcast(), net::detached);
  net::signal_set signals(s.ioc);
  if (handle_signals) {
    signals.add(SIGINT);
    signals.add(SIGTERM);
    signals.async_wait([this](const boost::system::error_code& ec, int) {
      if (!ec) stop();
    });
  }
  std::vector<std::thread> threads;
  for (int i = 1; i < s.config.server.threads; ++i) threads.emplace_back([&] { s.ioc.run(); });
  s.ioc.run();
  for (auto& t : threads) t.join();
}

void HttpServer::stop() { impl_->ioc.stop(); }

}  // namespace crowddrone::server
