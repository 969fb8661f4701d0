// The accept loop: each connection gets its own strand and an HTTP session;
// past server.max_connections a client gets a 503 built by Beast. An accept
// error (EMFILE when descriptors run out, ...) is logged and retried after a
// pause, never the end of the loop.
#include "server/live/listener.hpp"

#include <algorithm>
#include <atomic>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/redirect_error.hpp>
#include <boost/asio/signal_set.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>
#include <boost/asio/use_awaitable.hpp>
#include <thread>
#include <vector>

#include "server/live/log.hpp"
#include "server/live/session.hpp"

namespace crowddrone::server {

namespace {
using net::use_awaitable;
using tcp = net::ip::tcp;
}  // namespace

struct Listener::Impl {
  static constexpr int max_refusing = 16;  // 503s being written at once
  Config config;
  std::atomic<int> refusing{0};
  net::io_context ioc;
  tcp::acceptor acceptor;
  SessionContext ctx;

  Impl(const Config& c, LiveRun& r, FrameHub& f, const Router& ro, ServerCounters& co,
       study::Lobby* lobby)
      : config(c), ioc(c.server.threads), acceptor(ioc), ctx{config, r,  f,  ro,     co,
                                                             lobby,  {}, {}, nullptr} {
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

  // Past the limit: a complete 503 (Beast sets its length), then a short
  // drain of what the client sent so that closing does not reset the answer.
  // Plain socket operations under one deadline: nothing here waits long.
  static net::awaitable<void> refuse(tcp::socket accepted, std::atomic<int>& refusing) {
    struct InFlight {
      std::atomic<int>& n;
      ~InFlight() { n.fetch_sub(1); }
    } in_flight{refusing};
    // Shared with the deadline's handler, which may run after this frame ends.
    const auto socket = std::make_shared<tcp::socket>(std::move(accepted));
    net::steady_timer deadline(socket->get_executor());
    deadline.expires_after(std::chrono::seconds(1));
    deadline.async_wait(
        [weak = std::weak_ptr<tcp::socket>(socket)](const boost::system::error_code& e) {
          if (auto s = weak.lock(); s && !e) s->cancel();
        });
    http::response<http::string_body> res{http::status::service_unavailable, 11};
    res.set(http::field::content_type, "text/plain; charset=utf-8");
    res.set(http::field::retry_after, "5");
    res.set(http::field::connection, "close");
    res.body() = "server is at capacity\n";
    res.prepare_payload();
    boost::system::error_code ec;
    co_await http::async_write(*socket, res, net::redirect_error(use_awaitable, ec));
    if (!ec) socket->shutdown(tcp::socket::shutdown_send, ec);
    char sink[1024];
    while (!ec)
      co_await socket->async_read_some(net::buffer(sink), net::redirect_error(use_awaitable, ec));
    deadline.cancel();
  }

  net::awaitable<void> listen() {
    net::steady_timer pause(ioc);
    auto last_log = std::chrono::steady_clock::time_point{};
    for (;;) {
      boost::system::error_code ec;
      tcp::socket socket = co_await acceptor.async_accept(net::make_strand(ioc),
                                                          net::redirect_error(use_awaitable, ec));
      if (ec == net::error::operation_aborted) co_return;
      if (ec) {
        // Out of descriptors (EMFILE/ENFILE) or another passing failure: the
        // pending clients wait in the listen queue until some close.
        ctx.counters.accept_errors.fetch_add(1);
        const auto now = std::chrono::steady_clock::now();
        if (now - last_log > std::chrono::seconds(5)) {
          log().warn("accept: {} ({} errors so far); retrying every 100 ms", ec.message(),
                     ctx.counters.accept_errors.load());
          last_log = now;
        }
        pause.expires_after(std::chrono::milliseconds(100));
        co_await pause.async_wait(net::redirect_error(use_awaitable, ec));
        continue;
      }
      const auto ex = socket.get_executor();
      if (ctx.counters.connections.load() >= config.server.max_connections) {
        if (ctx.counters.refused.fetch_add(1) % 1000 == 0)
          log().warn("refused a client: {} connections is server.max_connections ({} refused)",
                     config.server.max_connections, ctx.counters.refused.load());
        // A few refusals at a time get their 503; past that, a flood of
        // clients is closed at once, so that refusing cannot use up the
        // descriptors the limit keeps in reserve.
        if (refusing.fetch_add(1) >= max_refusing) {
          refusing.fetch_sub(1);
          boost::system::error_code ignored;
          socket.close(ignored);
          continue;
        }
        net::co_spawn(ex, refuse(std::move(socket), refusing), LogCompletion{"refuse"});
        continue;
      }
      net::co_spawn(ex, serve_http(ctx, beast::tcp_stream(std::move(socket))),
                    LogCompletion{"http session"});
    }
  }
};

Listener::Listener(const Config& config, LiveRun& run, FrameHub& frames, const Router& router,
                   ServerCounters& counters, study::Lobby* lobby)
    : impl_(std::make_unique<Impl>(config, run, frames, router, counters, lobby)) {}

Listener::~Listener() { stop(); }

unsigned short Listener::port() const { return impl_->acceptor.local_endpoint().port(); }

boost::asio::any_io_executor Listener::executor() { return impl_->ioc.get_executor(); }

void Listener::set_admin(AdminFeed* feed) { impl_->ctx.admin = feed; }

void Listener::publish_admin(const std::shared_ptr<const std::string>& message) {
  publish_to_admins(impl_->ctx, message);
}

std::size_t Listener::admins() const {
  std::lock_guard lock(impl_->ctx.admins.mutex);
  return static_cast<std::size_t>(std::count_if(impl_->ctx.admins.sessions.begin(),
                                                impl_->ctx.admins.sessions.end(),
                                                [](const auto& w) { return !w.expired(); }));
}

std::vector<WorkerInfo> Listener::workers() const { return worker_infos(impl_->ctx); }

int Listener::kick(agg::MemberId member, const std::string& message) {
  return close_workers(
      impl_->ctx, [member](const WorkerInfo& w) { return w.joined && w.member == member; },
      message);
}

int Listener::kick_name(const std::string& name, const std::string& message) {
  return close_workers(
      impl_->ctx, [&name](const WorkerInfo& w) { return !name.empty() && w.name == name; },
      message);
}

void Listener::ban_name(const std::string& name) {
  std::lock_guard lock(impl_->ctx.workers.mutex);
  impl_->ctx.workers.banned.insert(name);
}

void Listener::run(bool handle_signals) {
  Impl& s = *impl_;
  net::co_spawn(s.ioc, s.listen(), LogCompletion{"accept loop"});
  net::co_spawn(net::make_strand(s.ioc), broadcast_state(s.ctx), LogCompletion{"state broadcast"});
  net::signal_set signals(s.ioc);
  if (handle_signals) {
    signals.add(SIGINT);
    signals.add(SIGTERM);
    signals.async_wait([this](const boost::system::error_code& ec, int sig) {
      if (ec) return;
      log().info("signal {}: stopping", sig);
      stop();
    });
  }
  std::vector<std::thread> threads;
  for (int i = 1; i < s.config.server.threads; ++i) threads.emplace_back([&] { s.ioc.run(); });
  s.ioc.run();
  for (auto& t : threads) t.join();
}

void Listener::stop() { impl_->ioc.stop(); }

}  // namespace crowddrone::server
