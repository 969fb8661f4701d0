// One HTTP connection: reads requests (with limits and a timeout), answers
// them through the socket-free Router, and hands the stream to a worker,
// dashboard or viewer session when the request asks for /ws, /ws/admin or
// /stream.mjpg. A response with a stream (a CSV export) goes out chunked.
#include <boost/asio/redirect_error.hpp>
#include <boost/asio/use_awaitable.hpp>
#include <boost/asio/write.hpp>
#include <boost/beast/websocket/error.hpp>
#include <boost/beast/websocket/rfc6455.hpp>

#include "server/live/log.hpp"
#include "server/live/session.hpp"

namespace crowddrone::server {

namespace {

using net::use_awaitable;
using tcp = net::ip::tcp;

// Counts a connection for as long as it lives.
class ConnectionGuard {
 public:
  explicit ConnectionGuard(ServerCounters& counters) : c_(counters) { c_.connections.fetch_add(1); }
  ~ConnectionGuard() { c_.connections.fetch_sub(1); }
  ConnectionGuard(const ConnectionGuard&) = delete;
  ConnectionGuard& operator=(const ConnectionGuard&) = delete;

 private:
  ServerCounters& c_;
};

http::response<http::string_body> plain(http::status status, unsigned version, std::string body) {
  http::response<http::string_body> res{status, version};
  res.set(http::field::content_type, "text/plain; charset=utf-8");
  res.body() = std::move(body);
  return res;
}

}  // namespace

bool is_ordinary_close(const boost::system::error_code& ec) {
  return ec == net::error::eof || ec == net::error::operation_aborted ||
         ec == net::error::connection_reset || ec == net::error::broken_pipe ||
         ec == net::error::not_connected || ec == beast::error::timeout ||
         ec == http::error::end_of_stream || ec == beast::websocket::error::closed;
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

net::awaitable<void> serve_http(SessionContext& ctx, beast::tcp_stream stream) {
  const ConnectionGuard guard(ctx.counters);
  const Config::Server& cfg = ctx.config.server;
  const auto timeout = std::chrono::duration_cast<std::chrono::steady_clock::duration>(
      std::chrono::duration<double>(cfg.request_timeout_s));
  std::string address;
  {
    boost::system::error_code ec;
    const auto ep = stream.socket().remote_endpoint(ec);
    if (!ec) address = ep.address().to_string();
  }
  beast::flat_buffer buffer;
  for (;;) {
    http::request_parser<http::string_body> parser;
    parser.header_limit(8 * 1024);
    parser.body_limit(static_cast<std::uint64_t>(cfg.max_request_body_bytes));
    stream.expires_after(timeout);
    boost::system::error_code ec;
    co_await http::async_read(stream, buffer, parser, net::redirect_error(use_awaitable, ec));
    if (ec) {
      if (ec == beast::error::timeout) ctx.counters.timeouts.fetch_add(1);
      if (ec == http::error::body_limit || ec == http::error::header_limit) {
        auto res = plain(http::status::payload_too_large, 11, "request too large\n");
        res.set(http::field::connection, "close");
        res.prepare_payload();
        co_await http::async_write(stream, res, net::redirect_error(use_awaitable, ec));
      } else if (!is_ordinary_close(ec)) {
        log().debug("http: bad request: {}", ec.message());
      }
      break;
    }
    Request req = parser.release();
    const std::string_view target(req.target().data(), req.target().size());
    const std::string_view path = target.substr(0, target.find('?'));
    if (path == "/ws" && beast::websocket::is_upgrade(req)) {
      stream.expires_never();  // the WebSocket's own timeouts take over
      co_await serve_worker(ctx, std::move(stream), std::move(req));
      co_return;
    }
    if (path == "/ws/admin" && beast::websocket::is_upgrade(req) && ctx.admin != nullptr) {
      stream.expires_never();
      co_await serve_admin(ctx, std::move(stream), std::move(req), std::move(address));
      co_return;
    }
    if (path == "/stream.mjpg" && req.method() == http::verb::get) {
      co_await serve_viewer(ctx, std::move(stream));
      co_return;
    }
    const HttpResponse r =
        ctx.router.handle({std::string(req.method_string()), std::string(target),
                           std::string(req[http::field::authorization]), req.body(), address});
    const bool head = req.method() == http::verb::head;
    if (r.stream && !head) {
      // Chunked: one chunk at a time, each under the request's timeout.
      http::response<http::empty_body> res{static_cast<http::status>(r.status), req.version()};
      res.set(http::field::server, "crowddrone");
      res.set(http::field::content_type, r.content_type);
      for (const auto& [k, v] : r.headers) res.set(k, v);
      res.keep_alive(req.keep_alive());
      res.chunked(true);
      http::response_serializer<http::empty_body> sr{res};
      stream.expires_after(timeout);
      co_await http::async_write_header(stream, sr, net::redirect_error(use_awaitable, ec));
      std::string chunk;
      bool more = true;
      while (more && !ec) {
        chunk.clear();
        try {
          more = r.stream(chunk);
        } catch (const std::exception& e) {
          log().warn("http: {} failed half way: {}", target, e.what());
          break;  // closing the connection tells the client the body is cut short
        }
        if (chunk.empty()) continue;
        stream.expires_after(timeout);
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
    res.set(http::field::server, "crowddrone");
    res.set(http::field::content_type, r.content_type);
    for (const auto& [k, v] : r.headers) res.set(k, v);
    res.keep_alive(req.keep_alive());
    if (!head) res.body() = r.body;
    res.prepare_payload();
    if (head) res.content_length(r.body.size());
    co_await http::async_write(stream, res, net::redirect_error(use_awaitable, ec));
    if (ec || !res.keep_alive()) break;
  }
  boost::system::error_code ignored;
  stream.socket().shutdown(tcp::socket::shutdown_send, ignored);
}

}  // namespace crowddrone::server
