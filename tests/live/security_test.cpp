// The server facing the internet, over real sockets: HTTPS and WSS with a
// certificate made by the openssl command and verified by the client, its
// reload on SIGHUP and the redirect from plain HTTP; foreign origins refused;
// caps per client address (any 127.0.0.0/8 address is this machine, so a
// test can be several clients); the message limits; malformed HTTP; the
// worker ids a page may give.
#include <openssl/ssl.h>
#include <openssl/x509.h>
#include <signal.h>

#include <atomic>
#include <boost/asio/ssl.hpp>
#include <boost/beast/ssl.hpp>
#include <ctime>
#include <deque>
#include <fstream>
#include <thread>

#include "tests/support/loopback.hpp"
#include "tests/support/server_process.hpp"

using namespace loopback;
namespace ssl = net::ssl;

namespace {

unsigned short free_port() {
  net::io_context ioc;
  tcp::acceptor a(ioc, tcp::endpoint(net::ip::make_address("127.0.0.1"), 0));
  return a.local_endpoint().port();
}

// A self-signed certificate for localhost and 127.0.0.1, by the openssl command.
void make_certificate(const fs::path& cert, const fs::path& key, const std::string& org) {
  const std::string cmd =
      "openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes -days 2 "
      "-keyout '" +
      key.string() + "' -out '" + cert.string() + "' -subj '/CN=localhost/O=" + org +
      "' -addext 'subjectAltName=DNS:localhost,IP:127.0.0.1' 2>/dev/null";
  REQUIRE(std::system(cmd.c_str()) == 0);
}

// An HTTPS client that verifies the server against `ca` files and the name
// localhost; `max_version` limits what it offers (0: any).
struct TlsClient {
  net::io_context ioc;
  ssl::context ctx{ssl::context::tls_client};
  std::optional<beast::ssl_stream<beast::tcp_stream>> stream;
  beast::error_code ec;

  TlsClient(unsigned short port, const std::vector<fs::path>& ca, int max_version = 0) {
    for (const auto& f : ca) ctx.load_verify_file(f.string());
    ctx.set_verify_mode(ssl::verify_peer);
    if (max_version != 0) {
      SSL_CTX_set_min_proto_version(ctx.native_handle(), TLS1_VERSION);
      SSL_CTX_set_max_proto_version(ctx.native_handle(), max_version);
      SSL_CTX_set_security_level(ctx.native_handle(), 0);
    }
    stream.emplace(ioc, ctx);
    SSL_set_tlsext_host_name(stream->native_handle(), "localhost");
    stream->set_verify_callback(ssl::host_name_verification("localhost"));
    beast::get_lowest_layer(*stream).connect(
        tcp::endpoint(net::ip::make_address("127.0.0.1"), port));
    beast::get_lowest_layer(*stream).expires_after(5s);
    ec = bounded(ioc,
                 [&](auto h) { stream->async_handshake(ssl::stream_base::client, std::move(h)); });
  }
  std::string organisation() {
    X509* cert = SSL_get1_peer_certificate(stream->native_handle());
    if (cert == nullptr) return "";
    char name[256];
    X509_NAME_get_text_by_NID(X509_get_subject_name(cert), NID_organizationName, name, sizeof name);
    X509_free(cert);
    return name;
  }
  http::response<http::string_body> get(const std::string& target) {
    http::request<http::empty_body> req{http::verb::get, target, 11};
    req.set(http::field::host, "localhost");
    beast::get_lowest_layer(*stream).expires_after(5s);
    ec = bounded(ioc, [&](auto h) { http::async_write(*stream, req, std::move(h)); });
    beast::flat_buffer b;
    http::response<http::string_body> res;
    if (!ec) ec = bounded(ioc, [&](auto h) { http::async_read(*stream, b, res, std::move(h)); });
    return res;
  }
};

void write_file(const fs::path& p, const std::string& text) { std::ofstream(p) << text; }

}  // namespace

TEST_CASE("HTTPS and WSS with a verified certificate, reloaded on SIGHUP, and the redirect",
          "[tls]") {
  const fs::path dir = fresh_dir("tls");
  const fs::path cert = dir / "cert.pem", key = dir / "key.pem";
  make_certificate(cert, key, "first");
  const unsigned short redirect = free_port();
  ServerProcess server(
      dir / "run.db",
      {"--set", "server.tls_cert=" + cert.string() + ",server.tls_key=" + key.string() +
                    ",server.redirect_http_port=" + std::to_string(redirect)});
  {
    TlsClient c(server.port(), {cert});
    REQUIRE_FALSE(c.ec);
    CHECK(c.organisation() == "first");
    const auto res = c.get("/api/health");
    REQUIRE_FALSE(c.ec);
    CHECK(res.result_int() == 200);
    CHECK_THAT(res.body(), Catch::Contains("\"status\":\"ok\""));
    CHECK(res.find(http::field::server) == res.end());  // no banner
  }
  {
    // A worker over WSS.
    TlsClient c(server.port(), {cert});
    REQUIRE_FALSE(c.ec);
    websocket::stream<beast::ssl_stream<beast::tcp_stream>&> ws(*c.stream);
    beast::get_lowest_layer(*c.stream).expires_after(5s);
    c.ec = bounded(c.ioc, [&](auto h) {
      ws.async_handshake("localhost", "/ws?workerId=SECURE", std::move(h));
    });
    REQUIRE_FALSE(c.ec);
    beast::flat_buffer b;
    c.ec = bounded(c.ioc, [&](auto h) { ws.async_read(b, std::move(h)); });
    REQUIRE_FALSE(c.ec);
    CHECK_THAT(beast::buffers_to_string(b.data()), Catch::Contains("\"welcome\""));
  }
  // A client that offers only TLS 1.1 is refused; so is plain HTTP on the TLS port.
  {
    TlsClient old(server.port(), {cert}, TLS1_1_VERSION);
    CHECK(old.ec);
    // The same client capped at 1.2 gets in: it is the server that refuses 1.1.
    TlsClient twelve(server.port(), {cert}, TLS1_2_VERSION);
    CHECK_FALSE(twelve.ec);
  }
  CHECK(status_of(raw_http(server.port(), "GET / HTTP/1.1\r\nHost: x\r\n\r\n")) == 0);
  // A client that does not trust the certificate fails verification.
  {
    const fs::path other = dir / "other.pem", other_key = dir / "other-key.pem";
    make_certificate(other, other_key, "other");
    TlsClient c(server.port(), {other});
    CHECK(c.ec);
  }
  // Plain HTTP on the redirect port: to the same target over HTTPS.
  const std::string moved = raw_http(redirect, "GET /?workerId=A HTTP/1.1\r\nHost: 127.0.0.1:" +
                                                   std::to_string(redirect) + "\r\n\r\n");
  CHECK(status_of(moved) == 301);
  CHECK_THAT(moved, Catch::Contains("Location: https://127.0.0.1:" + std::to_string(server.port()) +
                                    "/?workerId=A"));
  // A renewed certificate: SIGHUP, and new connections get it.
  const fs::path cert2 = dir / "cert2.pem", key2 = dir / "key2.pem";
  make_certificate(cert2, key2, "renewed");
  fs::copy_file(cert2, cert, fs::copy_options::overwrite_existing);
  fs::copy_file(key2, key, fs::copy_options::overwrite_existing);
  REQUIRE(::kill(server.pid(), SIGHUP) == 0);
  std::string org;
  for (int i = 0; i < 50 && org != "renewed"; ++i) {
    std::this_thread::sleep_for(100ms);
    TlsClient c(server.port(), {cert2});
    if (!c.ec) org = c.organisation();
  }
  CHECK(org == "renewed");
  // A broken pair on SIGHUP is logged, and the certificate in use kept.
  write_file(key, "not a key\n");
  REQUIRE(::kill(server.pid(), SIGHUP) == 0);
  std::string log;
  for (int i = 0; i < 50 && log.find("kept the certificate") == std::string::npos; ++i) {
    std::this_thread::sleep_for(100ms);
    log = server.stderr_text();
  }
  CHECK_THAT(log, Catch::Contains("kept the certificate in use"));
  TlsClient still(server.port(), {cert2});
  CHECK_FALSE(still.ec);
  CHECK(still.organisation() == "renewed");
  CHECK(server.stop(SIGTERM) == 0);
}

TEST_CASE("a missing certificate is a clear error at start", "[tls]") {
  const fs::path dir = fresh_dir("tls-missing");
  CHECK_THROWS_WITH(ServerProcess(dir / "run.db",
                                  {"--set", "server.tls_cert=" + (dir / "none.pem").string() +
                                                ",server.tls_key=" + (dir / "none.key").string()}),
                    Catch::Contains("server.tls_cert"));
}

TEST_CASE("WebSockets from a foreign page's origin are refused with 403", "[origin]") {
  const fs::path dir = fresh_dir("origin");
  ServerProcess server(dir / "run.db", {});
  const std::string own = "http://127.0.0.1:" + std::to_string(server.port());
  {
    From evil(server.port(), "/ws", "127.0.0.1", "http://evil.example");
    CHECK(evil.ec);
    CHECK(evil.status() == 403);
  }
  {
    From page(server.port(), "/ws", "127.0.0.1", own);
    REQUIRE_FALSE(page.ec);
    CHECK(page.status() == 101);
    CHECK(page.until("welcome").is_object());
    // Beast's handshake names Beast and its version unless told otherwise.
    CHECK(std::string(page.response[http::field::server]) == "crowddrone");
  }
  {
    From tool(server.port(), "/ws");  // not a browser: no Origin
    CHECK_FALSE(tool.ec);
  }
  {
    From admin(server.port(), "/ws/admin", "127.0.0.1", "http://evil.example");
    CHECK(admin.status() == 403);
  }
  CHECK_THAT(server.stderr_text(), Catch::Contains("origin: refused a WebSocket"));
  CHECK(server.stop(SIGTERM) == 0);

  // Behind a proxy: the configured public origin, and only it.
  ServerProcess proxied(dir / "run2.db",
                        {"--set", "server.allowed_origins=https://study.example.org"});
  {
    From page(proxied.port(), "/ws", "127.0.0.1", "https://study.example.org");
    CHECK_FALSE(page.ec);
  }
  {
    From own_host(proxied.port(), "/ws", "127.0.0.1",
                  "http://127.0.0.1:" + std::to_string(proxied.port()));
    CHECK(own_host.status() == 403);
  }
  CHECK(proxied.stop(SIGTERM) == 0);
}

TEST_CASE("Sybil limits: worker sockets and new members per address, logged", "[limits]") {
  const fs::path dir = fresh_dir("sybil");
  ServerProcess server(dir / "run.db",
                       {"--set", "limits.workers_per_address=3,limits.members_per_minute=4"});
  std::vector<std::unique_ptr<From>> open;
  for (int i = 0; i < 3; ++i) {
    open.push_back(std::make_unique<From>(server.port(), "/ws", "127.0.0.2"));
    REQUIRE_FALSE(open.back()->ec);
    REQUIRE(open.back()->until("welcome").is_object());
  }
  From fourth(server.port(), "/ws", "127.0.0.2");
  CHECK(fourth.status() == 429);
  From elsewhere(server.port(), "/ws", "127.0.0.3");  // another client is not held back
  CHECK_FALSE(elsewhere.ec);
  CHECK(elsewhere.until("welcome").is_object());
  // New members per minute: the 4th made this minute is the last. (The
  // three closed sockets' places come back once the server has read their
  // close: wait for it.)
  open.clear();
  for (int i = 0; i < 50; ++i) {
    const std::string h = get(server.port(), "/api/health");
    const auto j = nlohmann::json::parse(h.substr(h.find("\r\n\r\n") + 4), nullptr, false);
    if (!j.is_discarded() && j["limits"]["worker"]["open"] == 1) break;
    std::this_thread::sleep_for(100ms);
  }
  From member4(server.port(), "/ws", "127.0.0.2");
  CHECK(member4.until("welcome").is_object());
  From member5(server.port(), "/ws", "127.0.0.2");
  const auto refused = member5.until("error");
  REQUIRE(refused.is_object());
  CHECK(refused["code"] == "too_many_members");
  // A worker with a name it already flew under is no new member (it comes
  // back with the name's token, as the page does).
  From named(server.port(), "/ws?workerId=RETURNING", "127.0.0.4");
  const auto first = named.until("welcome");
  REQUIRE(first.is_object());
  const std::string token = first.value("token", "");
  REQUIRE_FALSE(token.empty());
  for (int i = 0; i < 5; ++i) {
    From again(server.port(), "/ws?workerId=RETURNING&token=" + token, "127.0.0.4");
    CHECK(again.until("welcome").is_object());
  }
  const std::string health = get(server.port(), "/api/health");
  CHECK_THAT(health, Catch::Contains("\"members_refused\":1"));
  const std::string log = server.stderr_text();
  CHECK_THAT(log, Catch::Contains("limits: refused a worker connection from 127.0.0.2"));
  CHECK_THAT(log, Catch::Contains("limits: refused a new member from 127.0.0.2"));
  CHECK(server.stop(SIGTERM) == 0);
}

TEST_CASE("HTTP connections per address, and /api/health answered past the limit", "[limits]") {
  const fs::path dir = fresh_dir("http-caps");
  ServerProcess server(dir / "run.db",
                       {"--set", "limits.http_per_address=3,server.max_connections=6"});
  net::io_context ioc;
  std::vector<std::unique_ptr<tcp::socket>> idle;
  const auto hold = [&](const std::string& from) {
    idle.push_back(std::make_unique<tcp::socket>(ioc));
    idle.back()->open(tcp::v4());
    idle.back()->bind(tcp::endpoint(net::ip::make_address(from), 0));
    idle.back()->connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), server.port()));
  };
  for (int i = 0; i < 3; ++i) hold("127.0.0.5");
  std::string refused;
  for (int i = 0; i < 20 && status_of(refused) != 503; ++i) {
    std::this_thread::sleep_for(100ms);
    refused = raw_http(server.port(), "GET / HTTP/1.1\r\nHost: x\r\n\r\n", 3000ms, "127.0.0.5");
  }
  CHECK(status_of(refused) == 503);
  CHECK(status_of(raw_http(server.port(), "GET / HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n",
                           3000ms, "127.0.0.6")) == 200);
  // Every connection taken: pages get 503, the health report still answers.
  for (int i = 0; i < 3; ++i) hold("127.0.0.7");
  std::string page;
  for (int i = 0; i < 20 && status_of(page) != 503; ++i) {
    std::this_thread::sleep_for(100ms);
    page = raw_http(server.port(), "GET / HTTP/1.1\r\nHost: x\r\n\r\n", 3000ms, "127.0.0.8");
  }
  CHECK(status_of(page) == 503);
  const std::string health =
      raw_http(server.port(), "GET /api/health HTTP/1.1\r\nHost: x\r\n\r\n", 3000ms, "127.0.0.8");
  CHECK(status_of(health) == 200);
  CHECK_THAT(health, Catch::Contains("\"limits\""));
  idle.clear();
  CHECK(server.stop(SIGTERM) == 0);
}

TEST_CASE("a flood of slow clients past every budget: the health report still answers",
          "[limits]") {
  const fs::path dir = fresh_dir("http-flood");
  ServerProcess server(dir / "run.db",
                       {"--set", "limits.http_per_address=0,server.max_connections=10", "--set",
                        "server.header_timeout_s=60"});
  const auto open_from = [&](net::io_context& ioc, const std::string& from) {
    auto s = std::make_unique<tcp::socket>(ioc);
    s->open(tcp::v4());
    s->bind(tcp::endpoint(net::ip::make_address(from), 0));
    s->connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), server.port()));
    return s;
  };
  net::io_context ioc;
  std::vector<std::unique_ptr<tcp::socket>> held;
  for (int i = 0; i < 10; ++i) held.push_back(open_from(ioc, "127.0.0.5"));  // every place
  // Slowloris, as if from many addresses: a request begun and never ended
  // (every other one the beginning of a health request), reconnecting as
  // fast as the server lets go.
  std::atomic<bool> stop{false};
  std::atomic<long> flood_connects{0};
  std::thread flood([&] {
    net::io_context fioc;
    std::deque<std::unique_ptr<tcp::socket>> open;
    while (!stop) {
      try {
        open.push_back(open_from(fioc, "127.0.0.9"));
        const std::string begun =
            flood_connects % 2 == 0 ? "GET / HTTP/1.1\r\nHost: x\r\n" : "GET /api/he";
        net::write(*open.back(), net::buffer(begun));
        ++flood_connects;
      } catch (const std::exception&) {
      }
      if (open.size() > 300) open.pop_front();
    }
  });
  std::this_thread::sleep_for(500ms);
  // A page past the budget: 503 (or closed, if the refusals' places are taken).
  const std::string page = raw_http(server.port(), "GET / HTTP/1.1\r\nHost: x\r\n\r\n");
  int answered = 0;
  for (int i = 0; i < 20; ++i) {
    const std::string health =
        raw_http(server.port(), "GET /api/health HTTP/1.1\r\nHost: x\r\n\r\n", 3000ms, "127.0.0.8");
    if (status_of(health) == 200) ++answered;
    std::this_thread::sleep_for(50ms);
  }
  stop = true;
  flood.join();
  INFO(flood_connects.load() << " slow connections; health answered " << answered << " of 20");
  CHECK(flood_connects.load() > 200);  // the flood was one
  // Before the refusals held their places only until the first bytes, a
  // flood like this one let through about one in six.
  CHECK(answered >= 14);
  CHECK((status_of(page) == 503 || page.empty()));
  held.clear();
  CHECK(server.stop(SIGTERM) == 0);
}

TEST_CASE("message limits: floods dropped unread, repeated bad messages closed", "[limits]") {
  const fs::path dir = fresh_dir("floods");
  ServerProcess server(dir / "run.db", {"--set",
                                        "limits.messages_per_s=5,limits.message_burst=10,"
                                        "limits.bad_messages=5"});
  {
    From c(server.port(), "/ws");
    REQUIRE(c.until("welcome").is_object());
    for (int i = 0; i < 200; ++i) c.send(R"({"type":"ping"})");
    int pongs = 0, told = 0;
    // States come at 10 Hz besides: read for a while, not until silence.
    const auto end = std::chrono::steady_clock::now() + 1500ms;
    while (std::chrono::steady_clock::now() < end) {
      const std::string m = c.read(700ms);
      if (m.empty()) break;
      const auto j = nlohmann::json::parse(m);
      if (j["type"] == "pong") ++pongs;
      if (j["type"] == "error" && j["code"] == "too_many_messages") ++told;
    }
    CHECK(pongs >= 10);
    CHECK(pongs <= 13);
    CHECK(told == 1);  // once per flood
    std::this_thread::sleep_for(1s);
    c.send(R"({"type":"ping"})");
    CHECK(c.until("pong").is_object());  // still open, and answered again
  }
  {
    From c(server.port(), "/ws");
    REQUIRE(c.until("welcome").is_object());
    for (int i = 0; i < 5; ++i) {
      c.send("{not json");
      std::this_thread::sleep_for(250ms);  // within the rate: each one is read
    }
    CHECK(c.until("error", 2000ms)["code"] == "bad_json");
    const auto closing = c.until("error", 3000ms);
    REQUIRE(closing.is_object());
    // The codes in order: four more bad_json, then bad_messages and the close.
    nlohmann::json last = closing;
    for (int i = 0; i < 10 && last.is_object() && last["code"] != "bad_messages"; ++i)
      last = c.until("error", 3000ms);
    REQUIRE(last.is_object());
    CHECK(last["code"] == "bad_messages");
    c.read(3000ms);
    CHECK(c.ec == websocket::error::closed);
    CHECK(c.ws.reason().code == websocket::close_code::policy_error);
  }
  const std::string health = get(server.port(), "/api/health");
  CHECK_THAT(health, Catch::Contains("\"closed_for_bad_messages\":1"));
  CHECK(server.stop(SIGTERM) == 0);
}

TEST_CASE("malformed HTTP is 400, and no Server banner", "[http]") {
  const fs::path dir = fresh_dir("http400");
  ServerProcess server(dir / "run.db", {});
  const unsigned short port = server.port();
  CHECK(status_of(raw_http(port, "GARBAGE\r\n\r\n")) == 400);
  CHECK(status_of(raw_http(port, "GET / HTTP/1.1\r\nConnection: close\r\n\r\n")) ==
        400);  // HTTP/1.1 without Host
  const std::string old = raw_http(port, "GET / HTTP/1.0\r\n\r\n");
  CHECK(status_of(old) == 200);  // HTTP/1.0 needs none
  const std::string page = raw_http(port, "GET / HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
  CHECK(status_of(page) == 200);
  CHECK_THAT(page, !Catch::Contains("Server:"));
  CHECK_THAT(page, !Catch::Contains("Beast"));
  CHECK(server.stop(SIGTERM) == 0);
}

TEST_CASE("worker ids: decoded once, invalid UTF-8 and anonymous-N refused", "[ids]") {
  const fs::path dir = fresh_dir("ids");
  ServerProcess server(dir / "run.db", {});
  const unsigned short port = server.port();
  From a(port, "/ws?workerId=%3Cb%3E");
  const auto wa = a.until("welcome");
  REQUIRE(wa.is_object());
  const std::string token = wa.value("token", "");
  REQUIRE_FALSE(token.empty());
  // One worker, however the URL spells it: the other spelling takes it back with its token.
  From b(port, "/ws?workerId=<b>&token=" + token);
  const auto wb = b.until("welcome");
  REQUIRE(wb.is_object());
  CHECK(wa["id"] == wb["id"]);
  From fake(port, "/ws?x=1&fooworkerId=EVIL&workerId=W1");
  REQUIRE(fake.until("welcome").is_object());
  for (const char* bad : {"/ws?workerId=%C3%28", "/ws?workerId=anonymous-1", "/ws?workerId=%0Aevil",
                          "/ws?workerId=aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa"
                          "aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa"}) {
    INFO(bad);
    From c(port, bad);
    const auto e = c.until("error");
    REQUIRE(e.is_object());
    CHECK(e["code"] == "bad_worker_id");
  }
  CHECK(server.stop(SIGTERM) == 0);
  Db db(dir / "run.db");
  CHECK(db.scalar("SELECT COUNT(*) FROM workers WHERE name = '<b>'") == 1);
  CHECK(db.scalar("SELECT COUNT(*) FROM workers WHERE name = 'W1'") == 1);
  CHECK(db.scalar("SELECT COUNT(*) FROM workers WHERE name LIKE 'anonymous-%'") == 0);
}

namespace {

// /api/health, parsed (null when it does not answer with JSON).
nlohmann::json health_of(unsigned short port) {
  return nlohmann::json::parse(body_of(get(port, "/api/health")), nullptr, false);
}

// The expiry a session token names ("<expiry>.<64 hex digits>"), or -1.
long long token_expiry(const std::string& token) {
  const auto dot = token.find('.');
  if (dot == std::string::npos || dot == 0 || token.size() - dot - 1 != 64) return -1;
  return std::stoll(token.substr(0, dot));
}

}  // namespace

// The demo's names, as the study's assignments: anyone who knows a workerId
// used to take over its member (and its weight).
TEST_CASE("demo: a workerId's first visit is given a token, an anonymous visitor none",
          "[ids][tokens]") {
  const fs::path dir = fresh_dir("demo-token-first");
  ServerProcess server(dir / "run.db", {"--set", "study.token_ttl_s=600"});
  From named(server.port(), "/ws?workerId=NEWCOMER");
  const auto welcome = named.until("welcome");
  REQUIRE(welcome.is_object());
  CHECK(welcome["mode"] == "demo");
  const std::string token = welcome.value("token", "");
  REQUIRE_FALSE(token.empty());
  // It lives study.token_ttl_s from now.
  const long long now = static_cast<long long>(std::time(nullptr));
  const long long expires = token_expiry(token);
  CHECK(expires >= now + 600 - 5);
  CHECK(expires <= now + 600 + 5);
  From anonymous(server.port(), "/ws");
  const auto plain = anonymous.until("welcome");
  REQUIRE(plain.is_object());
  CHECK_FALSE(plain.contains("token"));
  CHECK(server.stop(SIGTERM) == 0);
}

TEST_CASE("demo: a connected workerId without its token is refused, its member untouched",
          "[ids][tokens]") {
  const fs::path dir = fresh_dir("demo-token-refused");
  ServerProcess server(dir / "run.db", {});
  const unsigned short port = server.port();
  From owner(port, "/ws?workerId=OWNER");
  const auto welcome = owner.until("welcome");
  REQUIRE(welcome.is_object());
  const std::string token = welcome.value("token", "");
  REQUIRE_FALSE(token.empty());
  From other(port, "/ws?workerId=OTHER");
  const auto other_welcome = other.until("welcome");
  REQUIRE(other_welcome.is_object());
  const std::string other_token = other_welcome.value("token", "");
  REQUIRE_FALSE(other_token.empty());
  std::string tampered = token;
  tampered.back() = tampered.back() == '0' ? '1' : '0';
  // No token, another name's token, a token with one digit changed.
  for (const std::string& target :
       {std::string("/ws?workerId=OWNER"), "/ws?workerId=OWNER&token=" + other_token,
        "/ws?workerId=OWNER&token=" + tampered}) {
    INFO(target);
    From thief(port, target);
    const auto refused = thief.until("error");
    REQUIRE(refused.is_object());
    CHECK(refused["code"] == "bad_token");
    CHECK_THAT(refused["message"].get<std::string>(), Catch::Contains("in use"));
  }
  // The owner flies on, not told anything: its next message is its vote's ack.
  std::this_thread::sleep_for(200ms);
  owner.send(R"({"type":"vote","action":"left"})");
  nlohmann::json reply;
  do {
    reply = nlohmann::json::parse(owner.read(), nullptr, false);
  } while (reply.is_object() && (reply["type"] == "state" || reply["type"] == "you"));
  REQUIRE(reply.is_object());
  CHECK(reply["type"] == "vote_ack");
  const auto h = health_of(port);
  REQUIRE(h.is_object());
  CHECK(h["members"]["connected"] == 2);  // the owner and OTHER: no thief joined
  CHECK(server.stop(SIGTERM) == 0);
}

TEST_CASE("demo: a connected workerId's token takes it over, the old connection is closed",
          "[ids][tokens]") {
  const fs::path dir = fresh_dir("demo-token-takeover");
  ServerProcess server(dir / "run.db", {});
  const unsigned short port = server.port();
  From first(port, "/ws?workerId=MOVER");
  const auto welcome = first.until("welcome");
  REQUIRE(welcome.is_object());
  const std::string token = welcome.value("token", "");
  REQUIRE_FALSE(token.empty());
  From second(port, "/ws?workerId=MOVER&token=" + token);
  const auto again = second.until("welcome");
  REQUIRE(again.is_object());
  CHECK(again["id"] == welcome["id"]);  // the same member
  CHECK(again.value("token", "") == token);
  const auto closed = first.until("error");
  REQUIRE(closed.is_object());
  CHECK(closed["code"] == "taken_over");
  second.send(R"({"type":"vote","action":"forward"})");
  CHECK(second.until("vote_ack").is_object());
  const auto h = health_of(port);
  REQUIRE(h.is_object());
  CHECK(h["members"]["connected"] == 1);
  CHECK(server.stop(SIGTERM) == 0);
}

TEST_CASE("demo: a workerId that left is taken back within its token's life only with it",
          "[ids][tokens]") {
  const fs::path dir = fresh_dir("demo-token-left");
  ServerProcess server(dir / "run.db", {});
  const unsigned short port = server.port();
  nlohmann::json welcome;
  std::string token;
  {
    From gone(port, "/ws?workerId=LEAVER");
    welcome = gone.until("welcome");
    REQUIRE(welcome.is_object());
    token = welcome.value("token", "");
    REQUIRE_FALSE(token.empty());
    gone.ws.close(websocket::close_code::normal, gone.ec);
  }
  // The server has read the close: nobody is connected under the name.
  bool left = false;
  for (int i = 0; i < 50 && !left; ++i) {
    const auto h = health_of(port);
    left = h.is_object() && h["workers"] == 0;
    if (!left) std::this_thread::sleep_for(100ms);
  }
  REQUIRE(left);
  {
    From stranger(port, "/ws?workerId=LEAVER");
    const auto refused = stranger.until("error");
    REQUIRE(refused.is_object());
    CHECK(refused["code"] == "bad_token");
  }
  From back(port, "/ws?workerId=LEAVER&token=" + token);
  const auto again = back.until("welcome");
  REQUIRE(again.is_object());
  CHECK(again["id"] == welcome["id"]);
  CHECK(server.stop(SIGTERM) == 0);
}

TEST_CASE("a close code past 4999 is answered with 1002, a private one echoed", "[ws]") {
  const fs::path dir = fresh_dir("closecode");
  ServerProcess server(dir / "run.db", {});
  const unsigned short port = server.port();
  // The close reply's code, as the client's closing handshake reads it.
  const auto answer = [&](const std::string& target, std::uint16_t code) {
    From c(port, target);
    REQUIRE_FALSE(c.ec);
    c.ws.close(websocket::close_reason(code), c.ec);
    return static_cast<int>(c.ws.reason().code);
  };
  CHECK(answer("/ws?workerId=C1", 5000) == 1002);
  CHECK(answer("/ws?workerId=C2", 65535) == 1002);
  CHECK(answer("/ws?workerId=C3", 4999) == 4999);  // 4000-4999: private use, echoed
  CHECK(answer("/ws?workerId=C4", 1000) == 1000);
  CHECK(answer("/ws/admin", 5000) == 1002);
  CHECK(answer("/ws/admin", 3000) == 3000);
  // The server lives on.
  From after(port, "/ws?workerId=C5");
  CHECK(after.until("welcome").is_object());
  CHECK(server.stop(SIGTERM) == 0);
}
