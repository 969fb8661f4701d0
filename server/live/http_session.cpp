// One HTTP connection: reads requests (with limits and timeouts), answers
// them through the socket-free Router, and hands the stream to a worker,
// dashboard or viewer session when the request asks for /ws, /ws/admin or
// /stream.mjpg, once its page's origin and its address's caps allow (a
// dashboard's caps once its token is right: admin_session.cpp). A response
// with a stream (a CSV export) goes out chunked.
#include <boost/asio/redirect_error.hpp>
#include <boost/asio/use_awaitable.hpp>
#include <boost/asio/write.hpp>
#include <boost/beast/websocket/error.hpp>
#include <boost/beast/websocket/rfc6455.hpp>

#include "server/base/log.hpp"
#include "server/live/session.hpp"

namespace crowddrone::server {

namespace {

using net::use_awaitable;
using tcp = net::ip::tcp;

http::response<http::string_body> plain(http::status status, unsigned version, std::string body) {
  http::response<http::string_body> res{status, version};
  res.set(http::field::content_type, "text/plain; charset=utf-8");
  res.body() = std::move(body);
  return res;
}

std::chrono::steady_clock::duration seconds(double s) {
  return std::chrono::duration_cast<std::chrono::steady_clock::duration>(
      std::chrono::duration<double>(s));
}

// A request the parser could not read as HTTP (not the client going away).
bool is_malformed(const boost::system::error_code& ec) {
  return ec.category() == http::make_error_code(http::error::bad_target).category() &&
         ec != http::error::end_of_stream && ec != http::error::partial_message &&
         ec != http::error::need_more && ec != http::error::body_limit &&
         ec != http::error::header_limit;
}

// Logs one refusal in `every` (a flood of them is one line a while).
void log_refusal(std::atomic<std::uint64_t>& count, std::uint64_t every, const std::string& text) {
  if (count.fetch_add(1) % every == 0) log().info("{} ({} so far)", text, count.load());
}

std::atomic<std::uint64_t> origins_refused{0};

// Every X-Forwarded-For line, in order, as one list: a proxy that adds its
// own line must not leave the client's line to be read alone.
std::string forwarded_for(const Request& req) {
  std::string out;
  for (auto [it, end] = req.equal_range("X-Forwarded-For"); it != end; ++it) {
    if (!out.empty()) out += ',';
    out.append(it->value().data(), it->value().size());
  }
  return out;
}

template <class Stream>
net::awaitable<void> shutdown(Stream& stream) {
  boost::system::error_code ec;
  if constexpr (is_tls<Stream>) {
    beast::get_lowest_layer(stream).expires_after(std::chrono::seconds(2));
    co_await stream.async_shutdown(net::redirect_error(use_awaitable, ec));
  } else {
    stream.socket().shutdown(tcp::socket::shutdown_send, ec);
  }
}

}  // namespace

bool is_ordinary_close(const boost::system::error_code& ec) {
  return ec == net::error::eof || ec == net::error::operation_aborted ||
         ec == net::error::connection_reset || ec == net::error::broken_pipe ||
         ec == net::error::not_connected || ec == beast::error::timeout ||
         ec == http::error::end_of_stream || ec == beast::websocket::error::closed ||
         ec == net::ssl::error::stream_truncated;
}

void LogCompletion::operator()(const std::exception_ptr& e) const {
  if (!e) return;
  try {
    std::rethrow_exception(e);
  } catch (const boost::system::system_error& x) {
    if (is_ordinary_close(x.code()))
      log().debug("{}: {}", what, x.code().message());
    else
      log().warn("{}: {}", what, x.what());
  } catch (const std::exception& x) {
    log().error("{}: {}", what, x.what());
  }
}

template <class Stream>
net::awaitable<void> serve_http(SessionContext& ctx, Stream stream, AddressBook::Slot slot,
                                std::string peer) {
  const ConnectionGuard guard(ctx.counters);
  const Config::Server& cfg = ctx.config.server;
  const auto header_timeout = seconds(cfg.header_timeout_s);
  const auto timeout = seconds(cfg.request_timeout_s);
  auto& lowest = beast::get_lowest_layer(stream);
  beast::flat_buffer buffer;
  boost::system::error_code ec;
  for (;;) {
    http::request_parser<http::string_body> parser;
    parser.header_limit(8 * 1024);
    parser.body_limit(static_cast<std::uint64_t>(cfg.max_request_body_bytes));
    // The header (and the wait for it between requests) has the shorter time.
    lowest.expires_after(header_timeout);
    co_await http::async_read_header(stream, buffer, parser,
                                     net::redirect_error(use_awaitable, ec));
    if (!ec && !parser.is_done()) {
      lowest.expires_after(timeout);
      co_await http::async_read(stream, buffer, parser, net::redirect_error(use_awaitable, ec));
    }
    if (ec) {
      if (ec == beast::error::timeout) ctx.counters.timeouts.fetch_add(1);
      std::optional<http::response<http::string_body>> answer;
      if (ec == http::error::body_limit || ec == http::error::header_limit)
        answer = plain(http::status::payload_too_large, 11, "request too large\n");
      else if (is_malformed(ec))
        answer = plain(http::status::bad_request, 11, "bad request: " + ec.message() + "\n");
      else if (!is_ordinary_close(ec))
        log().debug("http: {}: {}", peer, ec.message());
      if (answer) {
        ctx.counters.bad_requests.fetch_add(1);
        answer->set(http::field::connection, "close");
        answer->prepare_payload();
        lowest.expires_after(timeout);
        co_await http::async_write(stream, *answer, net::redirect_error(use_awaitable, ec));
      }
      break;
    }
    Request req = parser.release();
    const auto respond = [&](http::status status, std::string body) -> net::awaitable<bool> {
      auto res = plain(status, req.version(), std::move(body));
      res.keep_alive(req.keep_alive());
      res.prepare_payload();
      lowest.expires_after(timeout);
      co_await http::async_write(stream, res, net::redirect_error(use_awaitable, ec));
      co_return !ec && res.keep_alive();
    };
    if (req.version() >= 11 && req.find(http::field::host) == req.end()) {
      ctx.counters.bad_requests.fetch_add(1);
      req.keep_alive(false);
      co_await respond(http::status::bad_request, "bad request: HTTP/1.1 needs a Host header\n");
      break;
    }
    const std::string_view target(req.target().data(), req.target().size());
    const std::string_view path = target.substr(0, target.find('?'));
    const bool worker = path == "/ws" && beast::websocket::is_upgrade(req);
    const bool admin = path == "/ws/admin" && beast::websocket::is_upgrade(req) && ctx.admin;
    const bool viewer = path == "/stream.mjpg" && req.method() == http::verb::get;
    if (worker || admin || viewer) {
      const std::string client = client_address(peer, forwarded_for(req), cfg.trusted_proxies);
      const std::string_view origin = req[http::field::origin];
      if ((worker || admin) && !origin_allowed(origin, req[http::field::host],
                                               page_over_tls(peer, req["X-Forwarded-Proto"],
                                                             is_tls<Stream>, cfg.trusted_proxies),
                                               cfg.allowed_origins)) {
        log_refusal(origins_refused, 100,
                    "origin: refused a WebSocket from " + client + " opened by a page of " +
                        std::string(origin));
        req.keep_alive(false);
        co_await respond(http::status::forbidden, "this page's origin may not connect\n");
        break;
      }
      if (admin) {
        // Counted among the dashboards only once its token is right, so that
        // sockets that never send it cannot keep the dashboard out: until
        // then (1 s to send it, 3 s in all at most) it keeps its place in the
        // HTTP budget.
        lowest.expires_never();  // the session's own timeouts take over
        co_await serve_admin(ctx, std::move(stream), std::move(req), std::move(slot), client);
        co_return;
      }
      const ConnectionKind kind = worker ? ConnectionKind::worker : ConnectionKind::viewer;
      AddressBook::Taken taken = ctx.book.take(kind, client);
      if (!taken.slot) {
        req.keep_alive(false);
        const bool address = taken.refusal == AddressBook::Refusal::address;
        co_await respond(
            address ? http::status::too_many_requests : http::status::service_unavailable,
            address ? "too many connections from your address\n" : "the server is at capacity\n");
        break;
      }
      slot = std::move(taken.slot);  // the HTTP budget's place is given back
      lowest.expires_never();        // the session's own timeouts take over
      if (worker)
        co_await serve_worker(ctx, std::move(stream), std::move(req), std::move(slot), client);
      else
        co_await serve_viewer(ctx, std::move(stream), std::move(slot));
      co_return;
    }
    // The dashboard's routes read the SQLite file: off the io threads.
    const bool blocking = Router::is_admin_route(path);
    HttpRequest asked{std::string(req.method_string()), std::string(target),
                      std::string(req[http::field::authorization]), req.body(),
                      client_address(peer, forwarded_for(req), cfg.trusted_proxies)};
    // (Not a conditional expression: GCC 12 miscompiles a co_await inside one.)
    HttpResponse r;
    if (blocking)
      r = co_await off_io(ctx, [&] { return ctx.router.handle(asked); });
    else
      r = ctx.router.handle(asked);
    const bool head = req.method() == http::verb::head;
    if (r.stream && !head) {
      // Chunked: one chunk at a time, each under the request's timeout.
      http::response<http::empty_body> res{static_cast<http::status>(r.status), req.version()};
      res.set(http::field::content_type, r.content_type);
      for (const auto& [k, v] : r.headers) res.set(k, v);
      res.keep_alive(req.keep_alive());
      res.chunked(true);
      http::response_serializer<http::empty_body> sr{res};
      lowest.expires_after(timeout);
      co_await http::async_write_header(stream, sr, net::redirect_error(use_awaitable, ec));
      std::string chunk;
      bool more = true;
      while (more && !ec) {
        chunk.clear();
        try {
          if (blocking)
            more = co_await off_io(ctx, [&] { return r.stream(chunk); });
          else
            more = r.stream(chunk);
        } catch (const std::exception& e) {
          log().warn("http: {} failed half way: {}", target, e.what());
          break;  // closing the connection tells the client the body is cut short
        }
        if (chunk.empty()) continue;
        lowest.expires_after(timeout);
        co_await net::async_write(stream, http::make_chunk(net::buffer(chunk)),
                                  net::redirect_error(use_awaitable, ec));
      }
      if (ec || more) break;
      co_await net::async_write(stream, http::make_chunk_last(),
                                net::redirect_error(use_awaitable, ec));
      if (ec || !res.keep_alive()) break;
      continue;
    }
    http::response<http::string_body> res{static_cast<http::status>(r.status), req.version()};
    res.set(http::field::content_type, r.content_type);
    for (const auto& [k, v] : r.headers) res.set(k, v);
    res.keep_alive(req.keep_alive());
    if (!head) res.body() = r.body;
    res.prepare_payload();
    if (head) res.content_length(r.body.size());
    lowest.expires_after(timeout);
    co_await http::async_write(stream, res, net::redirect_error(use_awaitable, ec));
    if (ec || !res.keep_alive()) break;
  }
  if (!ec || ec == http::error::end_of_stream) co_await shutdown(stream);
}

template net::awaitable<void> serve_http(SessionContext&, PlainStream, AddressBook::Slot,
                                         std::string);
template net::awaitable<void> serve_http(SessionContext&, TlsStream, AddressBook::Slot,
                                         std::string);

}  // namespace crowddrone::server
