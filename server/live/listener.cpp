// The accept loop: each connection gets its own strand and an HTTP session
// (after the TLS handshake, with a certificate). Past server.max_connections,
// or the HTTP budget, or its address's cap, a client gets a 503 built by
// Beast, unless its request is GET /api/health: that is answered, so that a
// monitor sees a full server as full, not as down. An accept error (EMFILE
// when descriptors run out, ...) is logged and retried after a pause, never
// the end of the loop. MJPEG viewers run on a thread of their own; with TLS,
// plain HTTP on server.redirect_http_port is redirected to HTTPS; SIGHUP
// reads the certificate again.
#include "server/live/listener.hpp"

#include <openssl/ssl.h>
#include <pthread.h>
#include <sys/socket.h>
#include <algorithm>
#include <array>
#include <atomic>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/redirect_error.hpp>
#include <boost/asio/signal_set.hpp>
#include <boost/asio/ssl/context.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>
#include <boost/asio/use_awaitable.hpp>
#include <optional>
#include <thread>
#include <vector>

#include "server/base/log.hpp"
#include "server/live/session.hpp"

namespace crowddrone::server {

namespace {
using net::use_awaitable;
using tcp = net::ip::tcp;
namespace ssl = net::ssl;

// A listening socket on bind:port (throws naming the address when it cannot).
void open_acceptor(tcp::acceptor& acceptor, const std::string& bind, int port) {
  boost::system::error_code ec;
  const auto address = net::ip::make_address(bind, ec);
  if (ec) throw std::runtime_error("server.bind: bad address '" + bind + "'");
  const tcp::endpoint ep(address, static_cast<unsigned short>(port));
  acceptor.open(ep.protocol(), ec);
  if (!ec) acceptor.set_option(net::socket_base::reuse_address(true), ec);
  if (!ec) acceptor.bind(ep, ec);
  if (!ec) acceptor.listen(net::socket_base::max_listen_connections, ec);
  if (ec)
    throw std::runtime_error("cannot listen on " + bind + ":" + std::to_string(port) + ": " +
                             ec.message());
}

// The server's TLS: 1.2 and 1.3 only, forward-secret AEAD suites (Mozilla's
// "intermediate" list for 1.2; OpenSSL's defaults for 1.3), the chain and
// key from PEM files. Throws std::runtime_error naming the file.
std::shared_ptr<ssl::context> make_tls(const Config::Server& cfg) {
  auto tls = std::make_shared<ssl::context>(ssl::context::tls_server);
  tls->set_options(ssl::context::default_workarounds | ssl::context::no_sslv2 |
                   ssl::context::no_sslv3 | ssl::context::no_tlsv1 | ssl::context::no_tlsv1_1 |
                   ssl::context::single_dh_use | ssl::context::no_compression);
  SSL_CTX* native = tls->native_handle();
  SSL_CTX_set_min_proto_version(native, TLS1_2_VERSION);
  SSL_CTX_set_cipher_list(native,
                          "ECDHE-ECDSA-AES128-GCM-SHA256:ECDHE-RSA-AES128-GCM-SHA256:"
                          "ECDHE-ECDSA-AES256-GCM-SHA384:ECDHE-RSA-AES256-GCM-SHA384:"
                          "ECDHE-ECDSA-CHACHA20-POLY1305:ECDHE-RSA-CHACHA20-POLY1305");
  boost::system::error_code ec;
  tls->use_certificate_chain_file(cfg.tls_cert, ec);
  if (ec)
    throw std::runtime_error("server.tls_cert: cannot use '" + cfg.tls_cert + "': " + ec.message());
  tls->use_private_key_file(cfg.tls_key, ssl::context::pem, ec);
  if (ec)
    throw std::runtime_error("server.tls_key: cannot use '" + cfg.tls_key + "': " + ec.message());
  if (SSL_CTX_check_private_key(native) != 1)
    throw std::runtime_error("server.tls_key: '" + cfg.tls_key + "' is not the key of '" +
                             cfg.tls_cert + "'");
  return tls;
}

AddressBook::Caps caps_of(const Config& c) {
  AddressBook::Caps caps;
  caps.max_http = c.server.max_http;
  caps.max_workers = c.server.max_workers;
  caps.max_viewers = c.server.max_viewers;
  caps.http_per_address = c.limits.http_per_address;
  caps.workers_per_address = c.limits.workers_per_address;
  caps.viewers_per_address = c.limits.viewers_per_address;
  caps.members_per_minute = c.limits.members_per_minute;
  return caps;
}

// The peer's address, an IPv4-mapped one (a listener on "::") as IPv4.
std::string peer_of(const tcp::socket& socket) {
  boost::system::error_code ec;
  const auto ep = socket.remote_endpoint(ec);
  return ec ? std::string() : normal_address(ep.address().to_string()).value_or(std::string());
}

// The request line of a health report (its version's digit may be either).
constexpr std::string_view health_line = "GET /api/health HTTP/1.";

// Whether an accepted client's first bytes, already there, ask for the
// health report (looked at, not read: nothing waits).
bool asks_for_health(tcp::socket& socket) {
  std::array<char, health_line.size()> line{};
  const ssize_t n =
      ::recv(socket.native_handle(), line.data(), line.size(), MSG_PEEK | MSG_DONTWAIT);
  return n == static_cast<ssize_t>(line.size()) &&
         std::string_view(line.data(), line.size()) == health_line;
}

// One place of `limit` taken in `count`, if one is free.
bool take_place(std::atomic<int>& count, int limit) {
  if (count.fetch_add(1) < limit) return true;
  count.fetch_sub(1);
  return false;
}

}  // namespace

struct Listener::Impl {
  // Refusals under way at once: half the descriptors serve keeps in reserve
  // past max_connections, which the store and the rest need too.
  static constexpr int max_refusing = descriptor_reserve / 2;
  // Past those, a client whose health request is there when it is accepted
  // still gets its answer, up to these many at once (a flood that keeps
  // max_refusing busy, on a busy machine, would otherwise close a monitor's
  // connection with the rest).
  static constexpr int max_refusing_health = descriptor_reserve / 4;
  static_assert(max_refusing + max_refusing_health < descriptor_reserve,
                "refusals must leave some of the reserve to the store and the listener");
  // What the sessions use comes first: the io_contexts, destroyed before it,
  // destroy the sessions still suspended in them (a Slot gives its place
  // back to the book; a session reads ctx).
  Config config;
  std::atomic<int> refusing{0};
  std::atomic<int> refusing_health{0};
  AddressBook book;
  mutable std::mutex tls_mutex;
  std::shared_ptr<ssl::context> tls;  // null: plain HTTP (set once; replaced on SIGHUP)
  const bool serving_tls;
  SessionContext ctx;
  net::io_context ioc;
  net::io_context video{1};
  net::io_context blocking{1};  // SessionContext::blocking
  tcp::acceptor acceptor;
  tcp::acceptor redirect;  // plain HTTP to HTTPS (open with TLS and redirect_http_port)
  unsigned short bound_port = 0;

  Impl(const Config& c, LiveRun& r, FrameHub& f, const Router& ro, ServerCounters& co,
       study::Lobby* lobby)
      : config(c),
        book(caps_of(c)),
        tls(c.server.tls_cert.empty() ? nullptr : make_tls(c.server)),
        serving_tls(tls != nullptr),
        ctx{config, r, f, ro, co, lobby, book, &video, &blocking, {}, {}, nullptr},
        ioc(c.server.threads),
        acceptor(ioc),
        redirect(ioc) {
    open_acceptor(acceptor, c.server.bind, c.server.port);
    bound_port = acceptor.local_endpoint().port();
    if (tls && c.server.redirect_http_port != 0)
      open_acceptor(redirect, c.server.bind, c.server.redirect_http_port);
  }

  std::shared_ptr<ssl::context> current_tls() const {
    std::lock_guard lock(tls_mutex);
    return tls;
  }

  // SIGHUP: the certificate files again (a renewed certificate); a bad pair
  // is logged and the one in use kept. Connections open keep theirs.
  void reload_tls() {
    if (config.server.tls_cert.empty()) {
      log().info("SIGHUP: no certificate to reload (plain HTTP)");
      return;
    }
    try {
      auto next = make_tls(config.server);
      std::lock_guard lock(tls_mutex);
      tls = std::move(next);
      log().info("SIGHUP: certificate reloaded from {}", config.server.tls_cert);
    } catch (const std::exception& e) {
      log().error("SIGHUP: kept the certificate in use: {}", e.what());
    }
  }

  // Past a limit: a 503 (Beast sets its length), or the health report when
  // that is what was asked (plain HTTP only: a TLS client is closed), so that
  // a monitor sees a full server as full, not as down. A refusal holds its
  // place among max_refusing only until its first bytes are there (100 ms
  // at most: a client sends its request line in its first packet), so that
  // clients that begin a request and never end it cannot keep the health
  // report from a monitor: unless the bytes are "GET /api/health HTTP/1.", a
  // 503 is written and the connection closed at once (what the client had
  // sent is read first, so that the close does not reset the answer). Only
  // the health report reads the whole request, and drains, within 1 s.
  static net::awaitable<void> refuse(tcp::socket accepted, std::atomic<int>& refusing,
                                     const Router* router) {
    struct InFlight {
      std::atomic<int>& n;
      ~InFlight() { n.fetch_sub(1); }
    } in_flight{refusing};
    // Shared with the deadline's handler, which may run after this frame ends.
    const auto socket = std::make_shared<tcp::socket>(std::move(accepted));
    net::steady_timer deadline(socket->get_executor());
    // Each deadline has its number: one that expired while the next was
    // being set (its handler already queued) cancels nothing.
    const auto armed = std::make_shared<int>(0);
    const auto cancel_at = [&](std::chrono::milliseconds after) {
      deadline.expires_after(after);
      deadline.async_wait([weak = std::weak_ptr<tcp::socket>(socket), armed,
                           mine = ++*armed](const boost::system::error_code& e) {
        if (auto s = weak.lock(); s && !e && *armed == mine) s->cancel();
      });
    };
    boost::system::error_code ec;
    http::response<http::string_body> res{http::status::service_unavailable, 11};
    res.set(http::field::content_type, "text/plain; charset=utf-8");
    res.set(http::field::retry_after, "5");
    res.set(http::field::connection, "close");
    res.body() = "server is at capacity\n";
    res.prepare_payload();
    cancel_at(std::chrono::milliseconds(100));
    co_await socket->async_wait(tcp::socket::wait_read, net::redirect_error(use_awaitable, ec));
    std::array<char, health_line.size()> line{};
    const std::size_t n =
        ec ? 0 : socket->receive(net::buffer(line), tcp::socket::message_peek, ec);
    deadline.cancel();
    if (ec || n == 0) co_return;  // nothing sent, or closed: nothing to answer
    // A monitor's request line comes whole in its first packet; anything
    // else (a line begun and not ended too) is answered 503 at once.
    if (router == nullptr || std::string_view(line.data(), n) != health_line) {
      std::vector<char> sent(std::min<std::size_t>(socket->available(ec), std::size_t{64} << 10));
      if (!sent.empty()) socket->receive(net::buffer(sent), 0, ec);
      // One short answer into an empty send buffer: written at once or not at all.
      socket->non_blocking(true, ec);
      http::write(*socket, res, ec);
      socket->shutdown(tcp::socket::shutdown_both, ec);
      co_return;
    }
    cancel_at(std::chrono::seconds(1));
    beast::flat_buffer buffer;
    http::request_parser<http::empty_body> parser;
    parser.header_limit(4096);
    co_await http::async_read_header(*socket, buffer, parser,
                                     net::redirect_error(use_awaitable, ec));
    if (ec) co_return;
    const HttpResponse r = router->handle({"GET", "/api/health", "", "", ""});
    res.result(static_cast<http::status>(r.status));
    res.set(http::field::content_type, r.content_type);
    res.erase(http::field::retry_after);
    res.body() = r.body;
    res.prepare_payload();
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
      // Small messages (a vote_ack after a state) go out at once: with Nagle's
      // algorithm one waits for the client's delayed ACK of the other (up to
      // 40 ms on Linux).
      socket.set_option(tcp::no_delay(true), ec);
      const auto ex = socket.get_executor();
      std::string peer = peer_of(socket);
      AddressBook::Taken taken;
      const bool full = ctx.counters.connections.load() >= config.server.max_connections;
      if (!full) {
        const auto& proxies = config.server.trusted_proxies;
        const bool proxy = std::find(proxies.begin(), proxies.end(), peer) != proxies.end();
        taken = book.take(ConnectionKind::http, peer, proxy);
      }
      if (!taken.slot) {
        if (ctx.counters.refused.fetch_add(1) % 1000 == 0 && full)
          log().warn("refused a client: {} connections is server.max_connections ({} refused)",
                     config.server.max_connections, ctx.counters.refused.load());
        // A few refusals at a time get their 503; past that, a flood of
        // clients is closed at once, so that refusing cannot use up the
        // descriptors the limit keeps in reserve.
        // A plaintext 503 is no answer to a TLS client: closed too.
        std::atomic<int>* counter = nullptr;
        if (!serving_tls) {
          if (take_place(refusing, max_refusing))
            counter = &refusing;
          else if (asks_for_health(socket) && take_place(refusing_health, max_refusing_health))
            counter = &refusing_health;
        }
        if (counter == nullptr) {
          boost::system::error_code ignored;
          socket.close(ignored);
          continue;
        }
        net::co_spawn(ex, refuse(std::move(socket), *counter, &ctx.router),
                      LogCompletion{"refuse"});
        continue;
      }
      if (auto t = current_tls()) {
        net::co_spawn(
            ex, serve_tls(std::move(socket), std::move(t), std::move(taken.slot), std::move(peer)),
            LogCompletion{"https session"});
        continue;
      }
      net::co_spawn(
          ex,
          serve_http(ctx, PlainStream(std::move(socket)), std::move(taken.slot), std::move(peer)),
          LogCompletion{"http session"});
    }
  }

  // The handshake, under the header's timeout, then HTTP over TLS.
  net::awaitable<void> serve_tls(tcp::socket socket, std::shared_ptr<ssl::context> context,
                                 AddressBook::Slot slot, std::string peer) {
    // Counted from the accept: a handshake holds a descriptor too.
    std::optional<ConnectionGuard> counted(std::in_place, ctx.counters);
    TlsStream stream(std::move(socket), *context);
    beast::get_lowest_layer(stream).expires_after(
        std::chrono::duration_cast<std::chrono::steady_clock::duration>(
            std::chrono::duration<double>(config.server.header_timeout_s)));
    boost::system::error_code ec;
    co_await stream.async_handshake(ssl::stream_base::server,
                                    net::redirect_error(use_awaitable, ec));
    if (ec) {
      ctx.counters.tls_failures.fetch_add(1);
      log().debug("tls: handshake with {} failed: {}", peer, ec.message());
      co_return;
    }
    counted.reset();  // serve_http counts it from here
    co_await serve_http(ctx, std::move(stream), std::move(slot), std::move(peer));
  }

  // server.redirect_http_port: every request is sent to the same target over
  // HTTPS on the server's port (301), one request per connection.
  net::awaitable<void> redirect_loop() {
    for (;;) {
      boost::system::error_code ec;
      tcp::socket socket = co_await redirect.async_accept(net::make_strand(ioc),
                                                          net::redirect_error(use_awaitable, ec));
      if (ec == net::error::operation_aborted) co_return;
      if (ec) {  // out of descriptors: wait as the main loop does
        net::steady_timer pause(ioc);
        pause.expires_after(std::chrono::milliseconds(100));
        co_await pause.async_wait(net::redirect_error(use_awaitable, ec));
        continue;
      }
      AddressBook::Taken taken = book.take(ConnectionKind::http, peer_of(socket));
      if (!taken.slot) continue;  // closed at once
      const auto ex = socket.get_executor();
      net::co_spawn(ex, redirect_one(PlainStream(std::move(socket)), std::move(taken.slot)),
                    LogCompletion{"redirect"});
    }
  }

  net::awaitable<void> redirect_one(PlainStream stream, AddressBook::Slot slot) {
    const ConnectionGuard guard(ctx.counters);
    beast::flat_buffer buffer;
    http::request_parser<http::empty_body> parser;
    parser.header_limit(8 * 1024);
    stream.expires_after(std::chrono::duration_cast<std::chrono::steady_clock::duration>(
        std::chrono::duration<double>(config.server.header_timeout_s)));
    boost::system::error_code ec;
    co_await http::async_read_header(stream, buffer, parser,
                                     net::redirect_error(use_awaitable, ec));
    if (ec) co_return;
    const auto& req = parser.get();
    const std::string_view host_port = req[http::field::host];
    http::response<http::string_body> res{http::status::moved_permanently, req.version()};
    res.set(http::field::content_type, "text/plain; charset=utf-8");
    res.set(http::field::connection, "close");
    const std::string location = https_location(host_port, req.target(), port());
    if (location.empty()) {
      res.result(http::status::bad_request);
      res.body() = "bad request: no Host to redirect to\n";
    } else {
      res.set(http::field::location, location);
      res.body() = "This server speaks HTTPS: " + location + "\n";
    }
    res.prepare_payload();
    co_await http::async_write(stream, res, net::redirect_error(use_awaitable, ec));
    stream.socket().shutdown(tcp::socket::shutdown_send, ec);
    (void)slot;
  }

  unsigned short port() const { return bound_port; }
};

Listener::Listener(const Config& config, LiveRun& run, FrameHub& frames, const Router& router,
                   ServerCounters& counters, study::Lobby* lobby)
    : impl_(std::make_unique<Impl>(config, run, frames, router, counters, lobby)) {}

Listener::~Listener() { stop(); }

unsigned short Listener::port() const { return impl_->port(); }

unsigned short Listener::redirect_port() const {
  return impl_->redirect.is_open() ? impl_->redirect.local_endpoint().port() : 0;
}

bool Listener::tls() const { return impl_->current_tls() != nullptr; }

void Listener::reload_tls() { impl_->reload_tls(); }

const AddressBook& Listener::book() const { return impl_->book; }

boost::asio::any_io_executor Listener::executor() { return impl_->ioc.get_executor(); }

void Listener::set_admin(AdminFeed* feed) { impl_->ctx.admin = feed; }

void Listener::publish_admin(const std::shared_ptr<const std::string>& message) {
  publish_to_admins(impl_->ctx, message);
}

std::size_t Listener::admins() const { return impl_->ctx.admins.size(); }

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

void Listener::ban_name(const std::string& name) { impl_->ctx.workers.ban(name); }

void Listener::run(bool handle_signals) {
  Impl& s = *impl_;
  net::co_spawn(s.ioc, s.listen(), LogCompletion{"accept loop"});
  if (s.redirect.is_open()) net::co_spawn(s.ioc, s.redirect_loop(), LogCompletion{"redirect"});
  net::co_spawn(net::make_strand(s.ioc), broadcast_state(s.ctx), LogCompletion{"state broadcast"});
  net::signal_set signals(s.ioc);
  std::function<void()> wait_signal;
  if (handle_signals) {
    signals.add(SIGINT);
    signals.add(SIGTERM);
    signals.add(SIGHUP);
    wait_signal = [&] {
      signals.async_wait([&, this](const boost::system::error_code& ec, int sig) {
        if (ec) return;
        if (sig == SIGHUP) {
          s.reload_tls();
          wait_signal();
          return;
        }
        log().info("signal {}: stopping", sig);
        stop();
      });
    };
    wait_signal();
  }
  // The video thread and the blocking one run until stop(), work or not.
  auto video_work = net::make_work_guard(s.video);
  std::thread video([&] { s.video.run(); });
  auto blocking_work = net::make_work_guard(s.blocking);
  std::thread blocking([&] {
    pthread_setname_np(pthread_self(), "crowddrone-read");
    s.blocking.run();
  });
  std::vector<std::thread> threads;
  for (int i = 1; i < s.config.server.threads; ++i) threads.emplace_back([&] { s.ioc.run(); });
  s.ioc.run();
  for (auto& t : threads) t.join();
  video_work.reset();
  s.video.stop();
  video.join();
  blocking_work.reset();
  s.blocking.stop();
  blocking.join();
}

void Listener::stop() {
  impl_->ioc.stop();
  impl_->video.stop();
  impl_->blocking.stop();
}

}  // namespace crowddrone::server
