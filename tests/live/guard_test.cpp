// The front end's checks without sockets: client addresses behind proxies,
// origins, worker ids, the message bucket, the connection budgets and the
// members per minute, the HTTPS redirect's location, and their configuration.
#include <catch2/catch.hpp>

#include "server/base/config.hpp"
#include "server/live/guard.hpp"
#include "server/live/router.hpp"

using namespace crowddrone::server;
using namespace std::chrono_literals;

TEST_CASE("client_address: the peer, or what a trusted proxy forwarded", "[guard]") {
  const std::vector<std::string> proxies = {"127.0.0.1", "10.0.0.2"};
  CHECK(client_address("203.0.113.9", "198.51.100.1", proxies) == "203.0.113.9");  // not a proxy
  CHECK(client_address("127.0.0.1", "198.51.100.1", proxies) == "198.51.100.1");
  CHECK(client_address("127.0.0.1", "", proxies) == "127.0.0.1");
  // Right to left, past our own proxies: a client cannot choose its address
  // by sending a header of its own (the left-most entry).
  CHECK(client_address("127.0.0.1", "1.1.1.1, 198.51.100.7, 10.0.0.2", proxies) == "198.51.100.7");
  CHECK(client_address("127.0.0.1", "garbage", proxies) == "127.0.0.1");
  CHECK(client_address("127.0.0.1", " 2001:db8::1 ", proxies) == "2001:db8::1");
  CHECK(client_address("127.0.0.1", "198.51.100.1", {}) == "127.0.0.1");  // no proxies trusted
  // A listener on "::" sees IPv4 clients as IPv4-mapped addresses: one spelling.
  CHECK(client_address("::ffff:203.0.113.9", "", proxies) == "203.0.113.9");
  CHECK(client_address("::ffff:127.0.0.1", "198.51.100.1", proxies) == "198.51.100.1");
  CHECK(client_address("127.0.0.1", "::ffff:198.51.100.2", proxies) == "198.51.100.2");
  CHECK(client_address("::1", "198.51.100.1", {"::ffff:127.0.0.1", "0:0:0:0:0:0:0:1"}) ==
        "198.51.100.1");  // proxies in any spelling
}

TEST_CASE("address_group: an IPv4 address, or an IPv6 address's /64", "[guard]") {
  CHECK(address_group("203.0.113.9") == "203.0.113.9");
  CHECK(address_group("::ffff:203.0.113.9") == "203.0.113.9");
  CHECK(address_group("2001:db8:1:2:aaaa:bbbb:cccc:dddd") == "2001:db8:1:2::/64");
  CHECK(address_group("2001:db8:1:2::1") == address_group("2001:db8:1:2:ffff::9"));
  CHECK(address_group("2001:db8:1:3::1") != address_group("2001:db8:1:2::1"));
  CHECK(address_group("not an address") == "not an address");
  // The caps count a /64 as one client.
  AddressBook::Caps caps;
  caps.workers_per_address = 2;
  caps.members_per_minute = 2;
  AddressBook book(caps);
  auto a = book.take(ConnectionKind::worker, "2001:db8:1:2::1");
  auto b = book.take(ConnectionKind::worker, "2001:db8:1:2::2");
  REQUIRE(a.slot);
  REQUIRE(b.slot);
  CHECK(book.take(ConnectionKind::worker, "2001:db8:1:2::3").refusal ==
        AddressBook::Refusal::address);
  CHECK(book.take(ConnectionKind::worker, "2001:db8:1:99::3").slot);  // another /64
  CHECK(book.open(ConnectionKind::worker, "2001:db8:1:2::77") == 2);
  CHECK(book.new_member("2001:db8:5::1"));
  CHECK(book.new_member("2001:db8:5::2"));
  CHECK_FALSE(book.new_member("2001:db8:5::3"));
}

TEST_CASE("page_over_tls: TLS here, or https forwarded by a trusted proxy only", "[guard]") {
  const std::vector<std::string> proxies{"127.0.0.1"};
  CHECK(page_over_tls("203.0.113.9", "", true, {}));
  CHECK_FALSE(page_over_tls("203.0.113.9", "", false, proxies));
  CHECK(page_over_tls("127.0.0.1", "https", false, proxies));
  CHECK(page_over_tls("::ffff:127.0.0.1", " HTTPS ", false, proxies));
  CHECK(page_over_tls("127.0.0.1", "http, https", false, proxies));        // what our proxy wrote
  CHECK_FALSE(page_over_tls("127.0.0.1", "https, http", false, proxies));  // a client's own first
  CHECK_FALSE(page_over_tls("127.0.0.1", "http", false, proxies));
  CHECK_FALSE(page_over_tls("127.0.0.1", "", false, proxies));
  CHECK_FALSE(page_over_tls("203.0.113.9", "https", false, proxies));  // not our proxy: ignored
  CHECK_FALSE(page_over_tls("127.0.0.1", "https", false, {}));
  // Behind nginx with TLS: the default origin check takes the page's https origin.
  CHECK(origin_allowed("https://study.example.org", "study.example.org",
                       page_over_tls("127.0.0.1", "https", false, proxies), {}));
  CHECK_FALSE(origin_allowed("https://study.example.org", "study.example.org",
                             page_over_tls("203.0.113.9", "https", false, proxies), {}));
}

TEST_CASE("origin_allowed: the page's own host by default, or the configured list", "[guard]") {
  CHECK(origin_allowed("", "x", false, {}));  // not a browser
  CHECK(origin_allowed("http://127.0.0.1:8080", "127.0.0.1:8080", false, {}));
  CHECK(origin_allowed("HTTP://Study.Example.org", "study.example.org", false, {}));
  CHECK(origin_allowed("https://study.example.org", "study.example.org:443", true, {}));
  CHECK_FALSE(origin_allowed("http://study.example.org", "study.example.org", true, {}));
  CHECK_FALSE(origin_allowed("http://evil.example", "127.0.0.1:8080", false, {}));
  CHECK_FALSE(origin_allowed("http://127.0.0.1:9090", "127.0.0.1:8080", false, {}));
  CHECK_FALSE(origin_allowed("null", "127.0.0.1:8080", false, {}));
  CHECK_FALSE(origin_allowed("http://x", "", false, {}));
  const std::vector<std::string> allowed = {"https://study.example.org"};
  CHECK(origin_allowed("https://study.example.org", "127.0.0.1:8080", false, allowed));
  CHECK_FALSE(origin_allowed("http://127.0.0.1:8080", "127.0.0.1:8080", false, allowed));
  CHECK(origin_allowed("http://anything", "h", false, {"*"}));
}

TEST_CASE("check_worker_id: UTF-8, no control characters, 64 bytes, no anonymous-N", "[guard]") {
  CHECK(check_worker_id("").empty());
  CHECK(check_worker_id("A1B2C3").empty());
  CHECK(check_worker_id("Zoë ✈").empty());
  CHECK(check_worker_id(std::string(64, 'x')).empty());
  CHECK_THAT(check_worker_id(std::string(65, 'x')), Catch::Contains("64 bytes"));
  CHECK_THAT(check_worker_id("\xC3\x28"), Catch::Contains("UTF-8"));
  CHECK_THAT(check_worker_id("\xFF"), Catch::Contains("UTF-8"));
  CHECK_THAT(check_worker_id("a\nb"), Catch::Contains("control"));
  CHECK_THAT(check_worker_id("anonymous-3"), Catch::Contains("anonymous"));
  CHECK(check_worker_id("anonymous").empty());
}

TEST_CASE("TokenBucket: a burst at once, then the rate", "[guard]") {
  const auto t0 = TokenBucket::Clock::now();
  TokenBucket b(10, 5, t0);
  int taken = 0;
  for (int i = 0; i < 20; ++i) taken += b.take(t0) ? 1 : 0;
  CHECK(taken == 5);
  CHECK_FALSE(b.take(t0 + 50ms));
  CHECK(b.take(t0 + 100ms));  // one more after a tenth of a second
  CHECK_FALSE(b.take(t0 + 100ms));
  taken = 0;
  for (int i = 0; i < 20; ++i) taken += b.take(t0 + 10s) ? 1 : 0;
  CHECK(taken == 5);  // never more than the burst
}

TEST_CASE("AddressBook: budgets per kind, caps per address, slots given back", "[guard]") {
  AddressBook::Caps caps;
  caps.max_workers = 5;
  caps.workers_per_address = 2;
  caps.max_viewers = 1;
  AddressBook book(caps);
  std::vector<AddressBook::Slot> held;
  for (int i = 0; i < 2; ++i) {
    auto t = book.take(ConnectionKind::worker, "10.0.0.1");
    REQUIRE(t.slot);
    held.push_back(std::move(t.slot));
  }
  auto third = book.take(ConnectionKind::worker, "10.0.0.1");
  CHECK_FALSE(third.slot);
  CHECK(third.refusal == AddressBook::Refusal::address);
  CHECK(book.take(ConnectionKind::worker, "10.0.0.1", /*exempt=*/true).slot);  // a trusted proxy
  CHECK(book.open(ConnectionKind::worker) == 2);  // the exempt one's slot was given back
  for (const char* a : {"10.0.0.2", "10.0.0.3", "10.0.0.4"}) {
    auto t = book.take(ConnectionKind::worker, a);
    REQUIRE(t.slot);
    held.push_back(std::move(t.slot));
  }
  auto over = book.take(ConnectionKind::worker, "10.0.0.9");
  CHECK_FALSE(over.slot);
  CHECK(over.refusal == AddressBook::Refusal::budget);
  CHECK(book.refused(ConnectionKind::worker) == 2);
  // Kinds have their own budgets.
  CHECK(book.take(ConnectionKind::viewer, "10.0.0.1").slot);
  held.erase(held.begin());  // one of 10.0.0.1's closes
  CHECK(book.open(ConnectionKind::worker, "10.0.0.1") == 1);
  auto again = book.take(ConnectionKind::worker, "10.0.0.1");
  CHECK(again.slot);
  // Moving a slot keeps one place; destroying all gives every place back.
  AddressBook::Slot moved = std::move(again.slot);
  CHECK(book.open(ConnectionKind::worker) == 5);
  held.clear();
  moved.release();
  CHECK(book.open(ConnectionKind::worker) == 0);
  CHECK(book.open(ConnectionKind::worker, "10.0.0.1") == 0);
}

TEST_CASE("AddressBook: new members per address per minute", "[guard]") {
  AddressBook::Caps caps;
  caps.members_per_minute = 3;
  AddressBook book(caps);
  const auto t0 = std::chrono::steady_clock::now();
  for (int i = 0; i < 3; ++i) CHECK(book.new_member("10.0.0.1", t0 + std::chrono::seconds(i)));
  CHECK_FALSE(book.new_member("10.0.0.1", t0 + 10s));
  CHECK(book.new_member("10.0.0.2", t0 + 10s));  // another address
  CHECK(book.members_refused() == 1);
  CHECK(book.new_member("10.0.0.1", t0 + 60s));  // the first has left the minute
  CHECK_FALSE(book.new_member("10.0.0.1", t0 + 60s));
  caps.members_per_minute = 0;  // no cap
  AddressBook open_book(caps);
  for (int i = 0; i < 100; ++i) CHECK(open_book.new_member("10.0.0.1", t0));
}

TEST_CASE("https_location: the same host and target over HTTPS", "[guard]") {
  CHECK(https_location("study.example.org", "/?workerId=A", 443) ==
        "https://study.example.org/?workerId=A");
  CHECK(https_location("127.0.0.1:8080", "/x", 8443) == "https://127.0.0.1:8443/x");
  CHECK(https_location("[::1]:80", "/", 8443) == "https://[::1]:8443/");
  CHECK(https_location("", "/", 443).empty());
  CHECK(https_location("evil.example/@x", "/", 443).empty());
  CHECK(https_location("h", "http://elsewhere/", 443) == "https://h/");  // never another host
}

TEST_CASE("configuration of TLS, origins, proxies and limits", "[guard][config]") {
  Config c;
  set_config_value(c, "server.allowed_origins", "https://a.example,https://b.example");
  CHECK(c.server.allowed_origins ==
        std::vector<std::string>{"https://a.example", "https://b.example"});
  CHECK_THROWS_WITH(set_config_value(c, "server.allowed_origins", "a.example"),
                    Catch::Contains("server.allowed_origins"));
  set_config_value(c, "server.trusted_proxies", "127.0.0.1,::1");
  CHECK(c.server.trusted_proxies == std::vector<std::string>{"127.0.0.1", "::1"});
  CHECK_THROWS_WITH(set_config_value(c, "server.trusted_proxies", "localhost"),
                    Catch::Contains("expected IP addresses"));
  set_config_value(c, "limits.workers_per_address", "3");
  CHECK(c.limits.workers_per_address == 3);
  CHECK_THROWS(set_config_value(c, "limits.members_per_minute", "-1"));
  set_config_value(c, "server.tls_cert", "cert.pem");
  CHECK_THROWS_WITH(validate(c), Catch::Contains("server.tls_key"));
  set_config_value(c, "server.tls_key", "key.pem");
  CHECK_NOTHROW(validate(c));
  c = Config{};
  set_config_value(c, "server.redirect_http_port", "8081");
  CHECK_THROWS_WITH(validate(c), Catch::Contains("redirect_http_port"));
}
