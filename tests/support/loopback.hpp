// Loopback clients for the tests of the live server: a WebSocket worker, raw
// HTTP, and a read-only look at the SQLite log. Header-only, Beast inside.
#pragma once

#include <sqlite3.h>
#include <unistd.h>

#include <boost/asio.hpp>
#include <boost/beast.hpp>
#include <catch2/catch.hpp>
#include <chrono>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <utility>

#include "tests/support/bounded.hpp"
#include "tests/support/eventually.hpp"
#include "tests/support/scratch.hpp"

namespace loopback {

namespace net = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
using tcp = net::ip::tcp;
using namespace std::chrono_literals;
namespace fs = std::filesystem;
using crowddrone::test::bounded;

inline fs::path fresh_dir(const std::string& name) {
  return crowddrone::test::scratch_dir("live-" + name);
}

// Reads messages with `read(timeout)` (one message, "" on timeout or close)
// until `wanted` holds for one, parsed (JSON objects only); returns it, or
// null when `timeout` has passed or the socket closed.
template <class Read, class Wanted>
nlohmann::json read_until(Read&& read, Wanted&& wanted, std::chrono::milliseconds timeout) {
  const auto end = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < end) {
    const std::string m = read(std::chrono::duration_cast<std::chrono::milliseconds>(
        end - std::chrono::steady_clock::now()));
    if (m.empty()) return nullptr;
    nlohmann::json j = nlohmann::json::parse(m, nullptr, false);
    if (j.is_discarded() || !j.is_object()) continue;
    if (wanted(j)) return j;
  }
  return nullptr;
}

struct Client {
  net::io_context ioc;
  websocket::stream<beast::tcp_stream> ws{ioc};
  beast::flat_buffer buffer;
  // The newest "you" message read (the worker's own part), as the page keeps it.
  nlohmann::json you;
  bool state_before_you = false;  // a state was read before any "you"

  Client(unsigned short port, const std::string& target) {
    beast::get_lowest_layer(ws).connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), port));
    beast::get_lowest_layer(ws).expires_after(10s);
    if (const beast::error_code ec =
            bounded(ioc, [&](auto h) { ws.async_handshake("127.0.0.1", target, std::move(h)); }))
      throw beast::system_error(ec);
    beast::get_lowest_layer(ws).expires_never();
  }
  void send(const std::string& text) { ws.write(net::buffer(text)); }
  // The next message, or "" on timeout / close.
  std::string read(std::chrono::milliseconds timeout = 3000ms) {
    beast::get_lowest_layer(ws).expires_after(timeout);
    buffer.clear();
    if (bounded(ioc, [&](auto h) { ws.async_read(buffer, std::move(h)); })) return "";
    return beast::buffers_to_string(buffer.data());
  }
  // Reads until a message of `type` arrives; returns it parsed (null on timeout).
  nlohmann::json until(const std::string& type, std::chrono::milliseconds timeout = 5000ms) {
    return read_until([this](std::chrono::milliseconds t) { return read(t); },
                      [&](const nlohmann::json& j) {
                        if (j.value("type", "") == "you") you = j;
                        if (j.value("type", "") == "state" && you.is_null())
                          state_before_you = true;
                        return j.value("type", "") == type;
                      },
                      timeout);
  }
  void vote(const std::string& action) { send(R"({"type":"vote","action":")" + action + "\"}"); }
};

// Sends raw bytes from the local address `from` and returns everything the
// server answers until it closes or `wait` passes.
inline std::string raw_http(unsigned short port, const std::string& bytes,
                            std::chrono::milliseconds wait = 3000ms,
                            const std::string& from = "127.0.0.1") {
  net::io_context ioc;
  beast::tcp_stream s(ioc);
  s.socket().open(tcp::v4());
  s.socket().bind(tcp::endpoint(net::ip::make_address(from), 0));
  s.connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), port));
  net::write(s, net::buffer(bytes));
  std::string out;
  char buf[4096];
  s.expires_after(wait);
  for (;;) {
    const auto [ec, n] = crowddrone::test::bounded_read_some(ioc, s, net::buffer(buf));
    out.append(buf, n);
    if (ec) break;
  }
  return out;
}

// The status of an HTTP/1.x response, 0 if there is none.
inline int status_of(const std::string& response) {
  if (response.rfind("HTTP/1.", 0) != 0 || response.size() < 12) return 0;
  return std::stoi(response.substr(9, 3));
}

inline std::string get(unsigned short port, const std::string& target) {
  return raw_http(port, "GET " + target + " HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
}

using crowddrone::test::eventually;

struct Db {
  sqlite3* db = nullptr;
  explicit Db(const fs::path& p) {
    REQUIRE(sqlite3_open_v2(p.c_str(), &db, SQLITE_OPEN_READONLY, nullptr) == SQLITE_OK);
  }
  ~Db() { sqlite3_close(db); }
  double scalar(const std::string& sql) {
    sqlite3_stmt* s = nullptr;
    REQUIRE(sqlite3_prepare_v2(db, sql.c_str(), -1, &s, nullptr) == SQLITE_OK);
    double v = sqlite3_step(s) == SQLITE_ROW ? sqlite3_column_double(s, 0) : -1;
    sqlite3_finalize(s);
    return v;
  }
  std::string text(const std::string& sql) {
    sqlite3_stmt* s = nullptr;
    REQUIRE(sqlite3_prepare_v2(db, sql.c_str(), -1, &s, nullptr) == SQLITE_OK);
    std::string v;
    if (sqlite3_step(s) == SQLITE_ROW && sqlite3_column_text(s, 0) != nullptr)
      v = reinterpret_cast<const char*>(sqlite3_column_text(s, 0));
    sqlite3_finalize(s);
    return v;
  }
};

// POSTs `body` to `target`, with `Authorization: Bearer token` when given.
inline std::string post(unsigned short port, const std::string& target, const std::string& token,
                        const std::string& body = "{}") {
  std::string req =
      "POST " + target + " HTTP/1.1\r\nHost: x\r\nConnection: close\r\n" +
      "Content-Type: application/json\r\nContent-Length: " + std::to_string(body.size()) + "\r\n";
  if (!token.empty()) req += "Authorization: Bearer " + token + "\r\n";
  return raw_http(port, req + "\r\n" + body);
}

/// One request parsed by Beast (so a chunked body arrives whole), with
/// `Authorization: Bearer token` when given.
inline http::response<http::string_body> fetch(unsigned short port, http::verb method,
                                               const std::string& target,
                                               const std::string& token = {},
                                               const std::string& body = {}) {
  net::io_context ioc;
  beast::tcp_stream s(ioc);
  s.connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), port));
  http::request<http::string_body> req{method, target, 11};
  req.set(http::field::host, "127.0.0.1");
  if (!token.empty()) req.set(http::field::authorization, "Bearer " + token);
  if (method == http::verb::post) req.set(http::field::content_type, "application/json");
  req.body() = body;
  req.prepare_payload();
  s.expires_after(10s);
  beast::flat_buffer buffer;
  http::response_parser<http::string_body> parser;
  parser.body_limit(64 * 1024 * 1024);
  beast::error_code ec = bounded(ioc, [&](auto h) { http::async_write(s, req, std::move(h)); });
  if (!ec) ec = bounded(ioc, [&](auto h) { http::async_read(s, buffer, parser, std::move(h)); });
  if (ec) throw beast::system_error(ec);
  return parser.release();
}

/// The body of an HTTP response.
inline std::string body_of(const std::string& response) {
  const auto at = response.find("\r\n\r\n");
  return at == std::string::npos ? std::string() : response.substr(at + 4);
}

// A WebSocket to `target` from the local address `from` (127.0.0.0/8), with an
// Origin header if given; `ec` holds why the upgrade failed (a 503 or 429 is in
// `response`), then why a read ended.
struct From {
  net::io_context ioc;
  websocket::stream<beast::tcp_stream> ws{ioc};
  beast::flat_buffer buffer;
  websocket::response_type response;
  beast::error_code ec;

  From(unsigned short port, const std::string& target, const std::string& from = "127.0.0.1",
       const std::string& origin = "") {
    auto& socket = beast::get_lowest_layer(ws).socket();
    socket.open(tcp::v4());
    socket.bind(tcp::endpoint(net::ip::make_address(from), 0));
    socket.connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), port));
    if (!origin.empty())
      ws.set_option(websocket::stream_base::decorator(
          [origin](websocket::request_type& req) { req.set(http::field::origin, origin); }));
    beast::get_lowest_layer(ws).expires_after(10s);
    ec = bounded(ioc, [&](auto h) {
      ws.async_handshake(response, "127.0.0.1:" + std::to_string(port), target, std::move(h));
    });
    beast::get_lowest_layer(ws).expires_never();
  }
  int status() const { return static_cast<int>(response.result_int()); }
  std::string read(std::chrono::milliseconds timeout = 3000ms) {
    beast::get_lowest_layer(ws).expires_after(timeout);
    buffer.clear();
    ec = bounded(ioc, [&](auto h) { ws.async_read(buffer, std::move(h)); });
    return ec ? std::string() : beast::buffers_to_string(buffer.data());
  }
  nlohmann::json until(const std::string& type, std::chrono::milliseconds timeout = 5000ms) {
    return read_until([this](std::chrono::milliseconds t) { return read(t); },
                      [&](const nlohmann::json& j) { return j.value("type", "") == type; },
                      timeout);
  }
  void send(const std::string& text) { ws.write(net::buffer(text), ec); }
};

}  // namespace loopback
