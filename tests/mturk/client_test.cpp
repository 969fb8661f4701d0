// The requester client against the MTurk test double over real loopback HTTP:
// every operation the study uses, the API's errors as messages, throttling
// and 5xx retried, a wrong secret, a dead endpoint, every call a mturk_calls
// row without a secret; then the pure parts (endpoints, credentials, the
// recruiting decision).
#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sqlite3.h>
#include <stdlib.h>
#include <sys/wait.h>
#include <unistd.h>

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <catch2/catch.hpp>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <thread>

extern char** environ;

#include "server/mturk/client.hpp"
#include "server/mturk/credentials.hpp"
#include "server/mturk/hit_watch.hpp"
#include "server/mturk/recruiter.hpp"
#include "server/store/store.hpp"
#include "tests/mturk/fake_mturk.hpp"
#include "tests/support/scratch.hpp"

using namespace crowddrone::server;
using namespace crowddrone::server::mturk;
namespace fs = std::filesystem;

namespace {

const fake_mturk::Options fake_options;

struct Rig {
  fake_mturk::FakeMturk fake;
  boost::asio::io_context ioc;
  Client client;
  explicit Rig(Credentials c = {fake_options.access_key_id, fake_options.secret_access_key, ""},
               Store* store = nullptr)
      : client(ioc.get_executor(),
               ClientConfig{parse_endpoint(fake.endpoint()), c, {4, 0.01, 0.05}, 5}, store) {}
  template <class T>
  T run(boost::asio::awaitable<T> t) {
    return run_sync(ioc, std::move(t));
  }
};

HitSpec spec(int n) {
  HitSpec s;
  s.url = "https://study.example/?a=1&b=2";
  s.frame_height = 700;
  s.max_assignments = n;
  s.reward_usd = 0.5;
  s.title = "Fly a drone";
  s.description = "Steer it with a crowd";
  s.keywords = "drone";
  s.qualifications.push_back(
      {std::string(approval_rate_qualification), "GreaterThanOrEqualTo", {95}, {}, ""});
  s.qualifications.push_back({std::string(locale_qualification), "EqualTo", {}, {"US"}, ""});
  static int made = 0;  // one token per HIT, as the CLI makes them
  s.unique_token =
      request_token("create", "test-" + std::to_string(++made) + "-" + std::to_string(::getpid()));
  return s;
}

// An ApiError's fields from a call that must throw one.
template <class F>
ApiError error_of(F&& f) {
  try {
    f();
  } catch (const ApiError& e) {
    return e;
  }
  FAIL("no ApiError");
  return ApiError("", 0, "", "", "");
}

}  // namespace

TEST_CASE("every operation of a study against the double", "[mturk][client]") {
  Rig r;
  const Hit h = r.run(r.client.create_hit(spec(3)));
  CHECK(h.id.size() > 5);
  CHECK(h.status == "Assignable");
  CHECK(h.max_assignments == 3);
  CHECK(h.reward_usd == Approx(0.5));
  CHECK(h.expires_at > h.created_at);
  const auto stored = r.fake.hits();
  REQUIRE(stored.size() == 1);
  CHECK(stored[0].question.find("<ExternalURL>https://study.example/?a=1&amp;b=2</ExternalURL>") !=
        std::string::npos);
  CHECK(stored[0].question.find("<FrameHeight>700</FrameHeight>") != std::string::npos);
  CHECK(stored[0].reward == "0.50");
  CHECK(stored[0].qualification_requirements.size() == 2);

  CHECK(r.run(r.client.get_hit(h.id)).title == "Fly a drone");
  r.run(r.client.create_hit(spec(2)));
  CHECK(r.run(r.client.list_hits()).size() == 2);

  // Workers accept and submit on MTurk's side; the requester sees the submissions.
  const std::string a1 = r.fake.accept(h.id, "W1");
  const std::string a2 = r.fake.accept(h.id, "W2");
  r.fake.accept(h.id, "W3");  // accepted, never submitted: not listed
  r.fake.submit(a1);
  r.fake.submit(a2);
  std::vector<Assignment> listed = r.run(r.client.list_assignments(h.id));
  REQUIRE(listed.size() == 2);
  CHECK(listed[0].status == "Submitted");
  CHECK(listed[0].hit == h.id);

  r.run(r.client.approve(a1, "thanks"));
  r.run(r.client.reject(a2, "did not fly"));
  listed = r.run(r.client.list_assignments(h.id));
  std::map<std::string, std::string> status;
  for (const Assignment& a : listed) status[a.id] = a.status;
  CHECK(status[a1] == "Approved");
  CHECK(status[a2] == "Rejected");
  // Approving twice is the API's error, with its message.
  const ApiError twice = error_of([&] { r.run(r.client.approve(a1, "")); });
  CHECK(twice.type == "RequestError");
  CHECK(twice.http_status == 400);

  r.run(r.client.send_bonus("W1", a1, 0.234, "waiting pay", request_token("waiting", a1)));
  REQUIRE(r.fake.bonuses().size() == 1);
  CHECK(r.fake.bonuses()[0].amount == "0.23");
  // The same token again: refused, recognised as done, no second bonus.
  const ApiError again = error_of([&] {
    r.run(r.client.send_bonus("W1", a1, 0.234, "waiting pay", request_token("waiting", a1)));
  });
  CHECK(again.token_already_used());
  CHECK(r.fake.bonuses().size() == 1);

  r.run(r.client.block_worker("W9", "spam"));
  const auto blocks = r.run(r.client.list_worker_blocks());
  REQUIRE(blocks.size() == 1);
  CHECK(blocks[0].worker == "W9");
  const auto failures = r.run(r.client.notify_workers("Come back", "A new flight", {"W1", "W9"}));
  REQUIRE(failures.size() == 1);
  CHECK(failures[0].worker == "W9");
  CHECK(r.fake.notifications().size() == 1);

  CHECK(r.run(r.client.account_balance()).available_usd < fake_options.balance_usd);

  // The participants' qualification: created once, found again by name, and it keeps them out.
  const std::string q = r.run(r.client.qualification_type("CrowdDrone test", "took part"));
  CHECK(r.run(r.client.qualification_type("CrowdDrone test", "took part")) == q);
  r.run(r.client.associate_qualification(q, "W1", 1));
  CHECK(r.fake.qualified_workers()[q].count("W1") == 1);
  HitSpec excluding = spec(2);
  excluding.qualifications.push_back({q, "DoesNotExist", {}, {}, "DiscoverPreviewAndAccept"});
  const Hit h2 = r.run(r.client.create_hit(excluding));
  CHECK_THROWS(r.fake.accept(h2.id, "W1"));
  CHECK_NOTHROW(r.fake.accept(h2.id, "W4"));

  // Expire, then delete once nothing is pending.
  r.run(r.client.update_expiration(h.id, 0));
  CHECK(r.run(r.client.get_hit(h.id)).status != "Assignable");
  CHECK_THROWS_AS(r.fake.accept(h.id, "W5"), std::runtime_error);
}

TEST_CASE("the API's errors are clear messages, and throttling is retried", "[mturk][client]") {
  Rig r;
  const ApiError missing = error_of([&] { r.run(r.client.get_hit("NOSUCHHIT")); });
  CHECK(missing.type == "RequestError");
  CHECK(std::string(missing.what()).find("MTurk GetHIT: RequestError: ") == 0);
  CHECK(std::string(missing.what()).find("NOSUCHHIT") != std::string::npos);

  r.fake.fail_next("GetAccountBalance", 2, "ThrottlingException", 400, "Rate exceeded");
  CHECK(r.run(r.client.account_balance()).available_usd > 0);
  CHECK(r.fake.calls()["GetAccountBalance"] == 3);

  r.fake.fail_next("GetAccountBalance", 1, "ServiceFault", 500);
  CHECK_NOTHROW(r.run(r.client.account_balance()));
  CHECK(r.fake.calls()["GetAccountBalance"] == 5);

  // Past the attempts: the throttling error itself.
  r.fake.fail_next("GetAccountBalance", 4, "ThrottlingException", 400, "Rate exceeded");
  const ApiError throttled = error_of([&] { r.run(r.client.account_balance()); });
  CHECK(throttled.type == "ThrottlingException");
  CHECK(r.fake.calls()["GetAccountBalance"] == 9);  // 4 attempts

  // A request error is not retried.
  r.fake.fail_next("GetAccountBalance", 1, "RequestError", 400, "bad");
  CHECK(error_of([&] { r.run(r.client.account_balance()); }).message == "bad");
  CHECK(r.fake.calls()["GetAccountBalance"] == 10);
}

TEST_CASE("a wrong secret gives the API's signature error, and never shows the secret",
          "[mturk][client]") {
  const std::string wrong = "this-is-the-wrong-secret-XYZ";
  Rig r({fake_options.access_key_id, wrong, ""});
  const ApiError e = error_of([&] { r.run(r.client.account_balance()); });
  CHECK(e.type == "InvalidSignatureException");
  const std::string text = e.what();
  CHECK(text.find("check the access key and secret") != std::string::npos);
  CHECK(text.find(wrong) == std::string::npos);
  CHECK(text.find(fake_options.secret_access_key) == std::string::npos);
  CHECK(r.fake.refused_signatures() == 1);  // not retried

  Rig k({"AKIDUNKNOWN", fake_options.secret_access_key, ""});
  CHECK(error_of([&] { k.run(k.client.account_balance()); }).type == "UnrecognizedClientException");
  // A session token is signed and sent.
  Rig t({fake_options.access_key_id, fake_options.secret_access_key, "session-token-1"});
  CHECK_NOTHROW(t.run(t.client.account_balance()));
}

TEST_CASE("no answer: the network error after the retries, clearly", "[mturk][client]") {
  boost::asio::io_context ioc;
  // A port nothing listens on: bind one and close it.
  unsigned short port = 0;
  {
    fake_mturk::FakeMturk f;
    port = f.port();
  }
  Client c(ioc.get_executor(),
           ClientConfig{parse_endpoint("http://127.0.0.1:" + std::to_string(port)),
                        {"AKID", "secret", ""},
                        {3, 0.01, 0.02},
                        2});
  try {
    run_sync(ioc, c.account_balance());
    FAIL("no error");
  } catch (const ApiError& e) {
    CHECK(e.type == "network");
    CHECK(e.http_status == 0);
    CHECK(std::string(e.what()).find("cannot reach http://127.0.0.1:") != std::string::npos);
  }
}

namespace {

// A TLS peer: `openssl s_server` with a throwaway certificate, which sends a
// fatal alert ("unrecognized name") unless the client's SNI is "localhost". It answers no POST, so
// a client whose handshake succeeded waits for its timeout.
struct TlsPeer {
  pid_t pid = -1;
  unsigned short port = 0;
  TlsPeer(const fs::path& cert, const fs::path& key) {
    {
      boost::asio::io_context ioc;
      boost::asio::ip::tcp::acceptor a(
          ioc, {boost::asio::ip::make_address("127.0.0.1"), 0});  // a free port, then closed
      port = a.local_endpoint().port();
    }
    std::vector<std::string> args = {"openssl",
                                     "s_server",
                                     "-quiet",
                                     "-www",
                                     "-accept",
                                     "127.0.0.1:" + std::to_string(port),
                                     "-cert",
                                     cert.string(),
                                     "-key",
                                     key.string(),
                                     "-servername",
                                     "localhost",
                                     "-servername_fatal",
                                     "-cert2",
                                     cert.string(),
                                     "-key2",
                                     key.string()};
    std::vector<char*> argv;
    for (auto& x : args) argv.push_back(x.data());
    argv.push_back(nullptr);
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_addopen(&fa, 0, "/dev/null", O_RDONLY, 0);
    posix_spawn_file_actions_addopen(&fa, 1, "/dev/null", O_WRONLY, 0);
    posix_spawn_file_actions_addopen(&fa, 2, "/dev/null", O_WRONLY, 0);
    REQUIRE(posix_spawnp(&pid, "openssl", &fa, nullptr, argv.data(), environ) == 0);
    posix_spawn_file_actions_destroy(&fa);
    for (int i = 0; i < 100; ++i) {  // until it listens
      boost::asio::io_context ioc;
      boost::asio::ip::tcp::socket sock(ioc);
      boost::system::error_code ec;
      sock.connect({boost::asio::ip::make_address("127.0.0.1"), port}, ec);
      if (!ec) return;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    FAIL("openssl s_server did not start");
  }
  ~TlsPeer() {
    ::kill(pid, SIGTERM);
    waitpid(pid, nullptr, 0);
  }
};

void make_certificate(const fs::path& cert, const fs::path& key, const std::string& names) {
  const std::string cmd =
      "openssl req -x509 -newkey rsa:2048 -nodes -days 1 -subj /CN=crowddrone-test"
      " -addext subjectAltName=" +
      names + " -keyout " + key.string() + " -out " + cert.string() + " >/dev/null 2>&1";
  REQUIRE(std::system(cmd.c_str()) == 0);
}

// The error of a GetAccountBalance at `url`, trusting `bundle` (the system's store when empty).
ApiError tls_error(const std::string& url, const fs::path& bundle) {
  if (bundle.empty())
    ::unsetenv("AWS_CA_BUNDLE");
  else
    ::setenv("AWS_CA_BUNDLE", bundle.c_str(), 1);
  boost::asio::io_context ioc;
  Client c(ioc.get_executor(),
           ClientConfig{parse_endpoint(url), {"AKID", "secret", ""}, {2, 0.01, 0.01}, 1.5});
  ::unsetenv("AWS_CA_BUNDLE");
  try {
    run_sync(ioc, c.account_balance());
  } catch (const ApiError& e) {
    return e;
  }
  FAIL("no error");
  return ApiError("", 0, "", "", "");
}

}  // namespace

TEST_CASE("https: the certificate and its host name are verified, SNI is sent", "[mturk][tls]") {
  const fs::path dir = crowddrone::test::scratch_dir("tls");
  const fs::path cert = dir / "cert.pem", key = dir / "key.pem";
  const fs::path other = dir / "other.pem", other_key = dir / "other-key.pem";
  make_certificate(cert, key, "DNS:localhost,IP:127.0.0.1");
  make_certificate(other, other_key, "DNS:other.example");
  TlsPeer peer(cert, key);
  const std::string url = "https://localhost:" + std::to_string(peer.port);

  // Not in the system's CA store: refused, at once (not retried).
  ApiError e = tls_error(url, {});
  CHECK(e.type == "network");
  CHECK(std::string(e.what()).find("certificate verify failed") != std::string::npos);
  // Trusted (AWS_CA_BUNDLE), for this name, with SNI "localhost": the handshake
  // passes; the peer then answers no POST, so the call times out.
  e = tls_error(url, cert);
  CHECK(e.type == "network");
  CHECK(std::string(e.what()).find("certificate") == std::string::npos);
  CHECK(std::string(e.what()).find("unrecognized name") == std::string::npos);
  // Another certificate in the bundle: refused.
  CHECK(std::string(tls_error(url, other).what()).find("certificate verify failed") !=
        std::string::npos);
  // The right certificate for another name: refused (host name verification).
  TlsPeer misnamed(other, other_key);
  CHECK(std::string(tls_error("https://localhost:" + std::to_string(misnamed.port), other).what())
            .find("certificate verify failed") != std::string::npos);
  // SNI "127.0.0.1" is not the peer's name: its fatal alert, though the certificate is trusted.
  CHECK(std::string(tls_error("https://127.0.0.1:" + std::to_string(peer.port), cert).what())
            .find("unrecognized name") != std::string::npos);
  CHECK_THROWS_WITH(
      [&] {
        ::setenv("AWS_CA_BUNDLE", (dir / "missing.pem").c_str(), 1);
        boost::asio::io_context ioc;
        Client c(ioc.get_executor(), ClientConfig{parse_endpoint(url), {"A", "s", ""}, {}, 1});
      }(),
      Catch::Contains("AWS_CA_BUNDLE"));
  ::unsetenv("AWS_CA_BUNDLE");
  fs::remove_all(dir);
}

TEST_CASE("every call is a row of mturk_calls, with no secret in it", "[mturk][client][store]") {
  const fs::path dir = crowddrone::test::scratch_dir("mturk-calls");
  const fs::path db = dir / "calls.db";
  {
    Store store(db);
    Rig r({fake_options.access_key_id, fake_options.secret_access_key, "tok-abc"}, &store);
    r.run(r.client.create_hit(spec(1)));
    r.fake.fail_next("GetAccountBalance", 1, "ThrottlingException", 400);
    r.run(r.client.account_balance());
    CHECK_THROWS(r.run(r.client.get_hit("NOSUCHHIT")));
    store.close();
  }
  sqlite3* c = nullptr;
  REQUIRE(sqlite3_open_v2(db.c_str(), &c, SQLITE_OPEN_READONLY, nullptr) == SQLITE_OK);
  sqlite3_stmt* s = nullptr;
  REQUIRE(sqlite3_prepare_v2(c,
                             "SELECT operation, status, IFNULL(error,''), attempts, "
                             "request || IFNULL(response,'') || IFNULL(message,'') "
                             "FROM mturk_calls ORDER BY id",
                             -1, &s, nullptr) == SQLITE_OK);
  std::vector<std::tuple<std::string, int, std::string, int>> rows;
  while (sqlite3_step(s) == SQLITE_ROW) {
    const std::string all = reinterpret_cast<const char*>(sqlite3_column_text(s, 4));
    CHECK(all.find(fake_options.secret_access_key) == std::string::npos);
    CHECK(all.find("tok-abc") == std::string::npos);
    rows.emplace_back(
        reinterpret_cast<const char*>(sqlite3_column_text(s, 0)), sqlite3_column_int(s, 1),
        reinterpret_cast<const char*>(sqlite3_column_text(s, 2)), sqlite3_column_int(s, 3));
  }
  sqlite3_finalize(s);
  sqlite3_close(c);
  REQUIRE(rows.size() == 3);
  using Row = std::tuple<std::string, int, std::string, int>;
  CHECK((rows[0] == Row{"CreateHIT", 200, "", 1}));
  CHECK((rows[1] == Row{"GetAccountBalance", 200, "", 2}));
  CHECK((rows[2] == Row{"GetHIT", 400, "RequestError", 1}));
}

TEST_CASE("endpoints: https anywhere, http only to loopback", "[mturk]") {
  const Endpoint sandbox = parse_endpoint(sandbox_endpoint);
  CHECK(sandbox.tls);
  CHECK(sandbox.host == "mturk-requester-sandbox.us-east-1.amazonaws.com");
  CHECK(sandbox.port == "443");
  CHECK(parse_endpoint("https://example.com:8443/").port == "8443");
  CHECK(parse_endpoint("https://example.com:8443/").url == "https://example.com:8443");
  CHECK(parse_endpoint("http://127.0.0.1:9000").host == "127.0.0.1");
  CHECK_FALSE(parse_endpoint("http://localhost:9000").tls);
  CHECK(parse_endpoint("http://[::1]:9000").host == "::1");
  CHECK_THROWS_WITH(parse_endpoint("http://example.com"), Catch::Contains("loopback"));
  CHECK_THROWS_WITH(parse_endpoint("http://10.0.0.1"), Catch::Contains("loopback"));
  CHECK_THROWS(parse_endpoint("ftp://example.com"));
  CHECK_THROWS(parse_endpoint("https://example.com/path"));
  CHECK_THROWS(parse_endpoint("https://:443"));
  CHECK_THROWS(parse_endpoint("https://example.com:99999"));
}

TEST_CASE("credentials: the environment, then the profile of the shared file", "[mturk]") {
  const fs::path file = crowddrone::test::scratch_file("credentials");
  std::ofstream(file) << "# comment\n[default]\naws_access_key_id = AKIDDEFAULT\n"
                         "aws_secret_access_key=secret-default \n\n; other\n[study]\n"
                         "aws_access_key_id=AKIDSTUDY\naws_secret_access_key = s2\n"
                         "aws_session_token = tok\n[broken]\naws_access_key_id = X\n"
                         "[half]\naws_secret_access_key = SUPERSECRET\n";
  ::unsetenv("AWS_ACCESS_KEY_ID");
  ::unsetenv("AWS_SECRET_ACCESS_KEY");
  ::unsetenv("AWS_SESSION_TOKEN");
  ::unsetenv("AWS_PROFILE");
  ::setenv("AWS_SHARED_CREDENTIALS_FILE", file.c_str(), 1);

  FoundCredentials f = find_credentials();
  CHECK(f.credentials.access_key_id == "AKIDDEFAULT");
  CHECK(f.credentials.secret_access_key == "secret-default");
  CHECK(f.source.find("profile 'default'") != std::string::npos);
  ::setenv("AWS_PROFILE", "study", 1);
  f = find_credentials();
  CHECK(f.credentials.access_key_id == "AKIDSTUDY");
  CHECK(f.credentials.session_token == "tok");
  CHECK(find_credentials("default").credentials.access_key_id == "AKIDDEFAULT");  // --profile wins
  CHECK_THROWS_WITH(find_credentials("nope"), Catch::Contains("no profile 'nope'"));
  CHECK_THROWS_WITH(find_credentials("broken"), Catch::Contains("aws_secret_access_key"));
  try {
    find_credentials("half");  // a secret without its key: named, never shown
    FAIL("no error");
  } catch (const CredentialsError& e) {
    CHECK(std::string(e.what()).find("profile 'half'") != std::string::npos);
    CHECK(std::string(e.what()).find("SUPERSECRET") == std::string::npos);
  }

  // The environment's keys win over the file.
  ::setenv("AWS_ACCESS_KEY_ID", "AKIDENV", 1);
  ::setenv("AWS_SECRET_ACCESS_KEY", "env-secret", 1);
  f = find_credentials();
  CHECK(f.credentials.access_key_id == "AKIDENV");
  CHECK(f.source == "environment");
  ::unsetenv("AWS_SECRET_ACCESS_KEY");
  CHECK_THROWS_WITH(find_credentials(), Catch::Contains("AWS_SECRET_ACCESS_KEY"));
  ::unsetenv("AWS_ACCESS_KEY_ID");
  ::setenv("AWS_SHARED_CREDENTIALS_FILE", (file.string() + ".missing").c_str(), 1);
  CHECK_THROWS_WITH(find_credentials(), Catch::Contains("cannot be read"));
  ::unsetenv("AWS_SHARED_CREDENTIALS_FILE");
  ::unsetenv("AWS_PROFILE");
  fs::remove(file);
}

TEST_CASE("the recruiting decision: fill to the target, expire when full, within limits",
          "[mturk][recruit]") {
  Settings s;
  s.batch = 4;
  s.margin = 2;
  s.max_open_hits = 2;
  s.budget_usd = 10;
  // Short by 5 + 2 of the margin: one HIT of the batch.
  RecruitDecision d = decide({0, false}, 5, s, 0, 0, 0, 0.5);
  CHECK(d.post == 4);
  CHECK_FALSE(d.expire_all);
  // Open assignments count as coming.
  CHECK(decide({0, false}, 5, s, 1, 4, 2.4, 0.5).post == 3);
  CHECK(decide({2, false}, 5, s, 1, 5, 2.4, 0.5).post == 0);
  // Full, or a flight: expire the open HITs, post nothing.
  d = decide({5, false}, 5, s, 1, 2, 2.4, 0.5);
  CHECK(d.expire_all);
  CHECK(d.post == 0);
  CHECK(decide({1, true}, 5, s, 2, 2, 2.4, 0.5).expire_all);
  CHECK_FALSE(decide({5, false}, 5, s, 0, 0, 2.4, 0.5).expire_all);
  // Never past max_open_hits, never past the budget.
  CHECK(decide({0, false}, 5, s, 2, 1, 2.4, 0.5).why == "max_open_hits");
  d = decide({0, false}, 5, s, 0, 0, 9.0, 0.5);  // 1.0 left: one assignment ($0.60)
  CHECK(d.post == 1);
  d = decide({0, false}, 5, s, 0, 0, 9.5, 0.5);
  CHECK(d.post == 0);
  CHECK(d.why == "budget");
  CHECK(decide({0, false}, 0, s, 0, 0, 0, 0.5).post == 0);
  // The fee: 20%, 40% from 10 assignments.
  CHECK(hit_cost_usd(1.0, 9) == Approx(10.8));
  CHECK(hit_cost_usd(1.0, 10) == Approx(14.0));
}

TEST_CASE("payment tokens are fixed per assignment and kind, and fit MTurk's 64 characters",
          "[mturk]") {
  const std::string a = request_token("waiting", "3XAMPLEASSIGNMENTID");
  CHECK(a == request_token("waiting", "3XAMPLEASSIGNMENTID"));
  CHECK(a != request_token("bonus", "3XAMPLEASSIGNMENTID"));
  CHECK(a != request_token("waiting", "3XAMPLEASSIGNMENTIE"));
  CHECK(a.size() <= 64);
  CHECK(format_usd(0.005) == "0.01");
  CHECK(format_usd(1.234) == "1.23");
  CHECK(format_usd(12) == "12.00");
}

TEST_CASE("the HITs watched: those that may still have an assignment being worked on",
          "[mturk][trust]") {
  const auto stored = [](std::string id, double expires, std::optional<double> expired) {
    StoredHit h;
    h.hit = std::move(id);
    h.endpoint = "http://127.0.0.1:1";
    h.expires_at = expires;
    h.expired_at = expired;
    return h;
  };
  // At 1000, with assignments of 600 s: H1 open, H2 expired by us at 500 (its
  // last accepted assignment may run to 1100), H3 long over, H4 listed until 2000.
  const std::vector<mturk::WatchedHit> open =
      mturk::open_hits({stored("H1", 5000, std::nullopt), stored("H2", 5000, 500),
                        stored("H3", 300, std::nullopt), stored("H4", 2000, std::nullopt)},
                       600, 1000);
  REQUIRE(open.size() == 3);
  CHECK(open[0].hit == "H1");
  CHECK(open[0].open_until == 5600);
  CHECK(open[1].hit == "H2");
  CHECK(open[1].open_until == 1100);
  CHECK(open[2].hit == "H4");
  CHECK(open[2].endpoint == "http://127.0.0.1:1");
  CHECK_FALSE(open[0].counts);  // until a GetHIT
}
