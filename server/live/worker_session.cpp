// The worker WebSocket (/ws) and the 10 Hz state broadcast. A session holds
// its member through a LiveRun::Lease for exactly as long as it lives, so no
// path out of it (close, error, exception, shutdown) leaks a member.
//
// Outbound, a worker has one latest-wins state slot and a small bounded queue
// of replies (welcome, vote_ack, pong, errors), drained by one writer
// coroutine on the session's strand, replies first: a state message can never
// evict an ack or an error, and a slow worker is sent the newest state only.
#include <boost/asio/redirect_error.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/use_awaitable.hpp>
#include <boost/beast/websocket.hpp>

#include "server/live/log.hpp"
#include "server/live/outbound.hpp"
#include "server/live/protocol.hpp"
#include "server/live/router.hpp"
#include "server/live/session.hpp"

namespace crowddrone::server {

namespace websocket = beast::websocket;
using net::use_awaitable;
using WsStream = websocket::stream<beast::tcp_stream>;

class WorkerSession : public std::enable_shared_from_this<WorkerSession> {
 public:
  WorkerSession(SessionContext& ctx, beast::tcp_stream stream)
      : ws_(std::move(stream)), signal_(ws_.get_executor()), ctx_(ctx) {
    signal_.expires_at(net::steady_timer::time_point::max());
  }
  ~WorkerSession() { end_membership(); }
  WorkerSession(const WorkerSession&) = delete;
  WorkerSession& operator=(const WorkerSession&) = delete;

  agg::MemberId member() const { return lease_.member(); }

  // From any thread: this worker's newest state (replaces an unsent one).
  void send_state(std::shared_ptr<const std::string> msg) {
    net::post(ws_.get_executor(), [self = shared_from_this(), m = std::move(msg)]() mutable {
      self->out_.state(std::move(m));
      self->signal_.cancel();
    });
  }

  net::awaitable<void> run(Request req) {
    ws_.set_option(websocket::stream_base::timeout::suggested(beast::role_type::server));
    ws_.read_message_max(static_cast<std::size_t>(ctx_.config.server.max_ws_frame_bytes));
    co_await ws_.async_accept(req, use_awaitable);
    const std::string name = worker_id_from_target(req.target());
    lease_ = ctx_.run.join(name);
    ctx_.counters.ws_sessions.fetch_add(1);
    counted_ = true;
    log().info("join: member {} ({}), {} workers", lease_.member(),
               name.empty() ? "anonymous" : name, workers_now());
    {
      std::lock_guard lock(ctx_.workers.mutex);
      std::erase_if(ctx_.workers.sessions, [](const auto& w) { return w.expired(); });
      ctx_.workers.sessions.push_back(weak_from_this());
    }
    reply(protocol::encode(protocol::Welcome{lease_.member(), ctx_.run.scenario().name}));
    net::co_spawn(ws_.get_executor(), write_loop(shared_from_this()),
                  LogCompletion{"worker write"});
    beast::flat_buffer buffer;
    boost::system::error_code ec;
    for (;;) {
      buffer.clear();
      co_await ws_.async_read(buffer, net::redirect_error(use_awaitable, ec));
      if (ec) break;
      handle(beast::buffers_to_string(buffer.data()), ws_.got_text());
    }
    if (ec == websocket::error::message_too_big) {
      ctx_.counters.oversized.fetch_add(1);
      log().info("member {}: frame over {} bytes, closed with 1009", lease_.member(),
                 ctx_.config.server.max_ws_frame_bytes);
    } else if (!is_ordinary_close(ec)) {
      log().warn("member {}: {}", lease_.member(), ec.message());
    }
    closed_ = true;
    signal_.cancel();
    end_membership();
  }

 private:
  std::uint64_t workers_now() const { return ctx_.counters.ws_sessions.load(); }

  // The member leaves (if this session still holds it): at the end of run(),
  // or in the destructor on any other way out.
  void end_membership() {
    if (!counted_) return;
    counted_ = false;
    ctx_.counters.ws_sessions.fetch_sub(1);
    log().info("leave: member {}, {} workers", lease_.member(), workers_now());
    lease_.release();
  }

  // On the strand: queue a reply; past the limit (a worker that sends but
  // never reads) it is dropped and counted.
  void reply(std::string text) {
    if (!out_.reply(std::move(text))) {
      ctx_.counters.replies_dropped.fetch_add(1);
      return;
    }
    signal_.cancel();
  }

  void reply_error(const protocol::Error& e) {
    ctx_.counters.bad_messages.fetch_add(1);
    reply(protocol::encode(e));
  }

  void handle(const std::string& payload, bool is_text) {
    auto parsed = protocol::parse_client(payload, is_text);
    if (const auto* e = std::get_if<protocol::Error>(&parsed)) return reply_error(*e);
    const auto& msg = std::get<protocol::ClientMessage>(parsed);
    if (std::holds_alternative<protocol::Ping>(msg))
      return reply(protocol::encode(protocol::Pong{}));
    const agg::Action action = std::get<protocol::Vote>(msg).action;
    switch (ctx_.run.vote(lease_.member(), action)) {
      case VoteResult::accepted:
        told_rate_limited_ = false;
        reply(protocol::encode(protocol::VoteAck{action}));
        break;
      case VoteResult::rate_limited:
        if (!told_rate_limited_) {  // answered once per flood
          told_rate_limited_ = true;
          log().info("member {}: rate limited", lease_.member());
          reply_error(protocol::rate_limited());
        }
        break;
      case VoteResult::not_joined:
      case VoteResult::finished: reply_error(protocol::not_joined()); break;
    }
  }

  static net::awaitable<void> write_loop(std::shared_ptr<WorkerSession> self) {
    boost::system::error_code ec;
    while (!self->closed_ && !ec) {
      std::optional<Outbound::Message> next = self->out_.next();
      if (!next) {
        boost::system::error_code wait_ec;
        co_await self->signal_.async_wait(net::redirect_error(use_awaitable, wait_ec));
        continue;
      }
      const std::string& text = std::holds_alternative<std::string>(*next)
                                    ? std::get<std::string>(*next)
                                    : *std::get<std::shared_ptr<const std::string>>(*next);
      self->ws_.text(true);
      co_await self->ws_.async_write(net::buffer(text), net::redirect_error(use_awaitable, ec));
    }
    if (ec && !is_ordinary_close(ec)) log().debug("worker write: {}", ec.message());
  }

  WsStream ws_;
  net::steady_timer signal_;  // never expires: the writer's condition variable
  SessionContext& ctx_;
  LiveRun::Lease lease_;
  bool counted_ = false;
  bool closed_ = false;
  bool told_rate_limited_ = false;
  Outbound out_;
};

net::awaitable<void> serve_worker(SessionContext& ctx, beast::tcp_stream stream, Request req) {
  auto session = std::make_shared<WorkerSession>(ctx, std::move(stream));
  co_await session->run(std::move(req));
}

net::awaitable<void> broadcast_state(SessionContext& ctx) {
  net::steady_timer timer(co_await net::this_coro::executor);
  const auto period = std::chrono::duration_cast<std::chrono::steady_clock::duration>(
      std::chrono::duration<double>(1.0 / ctx.config.server.state_hz));
  auto next = std::chrono::steady_clock::now();
  std::vector<std::shared_ptr<WorkerSession>> live;
  for (;;) {
    next += period;
    timer.expires_at(next);
    co_await timer.async_wait(use_awaitable);
    const std::shared_ptr<const LiveState> st = ctx.run.state();
    live.clear();
    {
      std::lock_guard lock(ctx.workers.mutex);
      for (const auto& w : ctx.workers.sessions)
        if (auto s = w.lock()) live.push_back(std::move(s));
    }
    protocol::StateEncoder encoder(st->shared);
    for (const auto& s : live) {
      protocol::You you;
      you.id = s->member();
      if (auto m = st->members.find(you.id); m != st->members.end()) {
        you.last_vote = m->second.last_vote;
        you.weight = m->second.weight;
      }
      you.leader = st->shared.leader == you.id;
      s->send_state(std::make_shared<const std::string>(encoder.encode(you)));
    }
  }
}

}  // namespace crowddrone::server
