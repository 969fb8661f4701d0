// The SigV4 signer against AWS's own test suite (tests/mturk/data, read
// from disk: every folder of it, checked against the table below so that a
// case added to the suite fails here until it is looked at), then the shape
// of an MTurk call, signed with and without a session token, against
// signatures computed independently with botocore's SigV4Auth.
#include <algorithm>
#include <catch2/catch.hpp>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "server/mturk/sigv4.hpp"

using namespace crowddrone::server::mturk;
namespace fs = std::filesystem;

namespace {

const fs::path suite_dir = CROWDDRONE_SIGV4_SUITE;

// The suite's parameters (its README).
const Credentials suite_credentials{"AKIDEXAMPLE", "wJalrXUtnFEMI/K7MDENG+bPxRfiCYEXAMPLEKEY", ""};
const Scope suite_scope{"us-east-1", "service"};
constexpr std::string_view suite_time = "20150830T123600Z";
// post-sts-token/readme.txt
const std::string suite_session_token =
    "AQoDYXdzEPT//////////wEXAMPLEtc764bNrC9SAPBSM22wDOk4x4HIZ8j4FZTwdQWLWsKWHGBuFqwAeMicRXmxfpSPfI"
    "eoIYRqTflfKD8YUuwthAx7mSEI/qkPpKPi/kMcGdQrmGdeehM4IC1NtBmUpp2wUE8phUZampKsburEDy0KPkyQDYwT7WZ0"
    "wq5VSXDvp75YU9HFvlRd8Tx6q6fE8YQcHNVXAkiY9q6d+xo0rKwT38xVqr7ZD0u0iPPkUL64lIZbqBAz+scqKmlzm8FDry"
    "pNC9Yjc8fPOLn9FX9KSYvKTr4rvx3iSIlTJabIQwj2ICCR/oLxBA==";

// Every case of the suite. The issue asks for the cases of POST requests and
// headers; the others (GET query strings, UTF-8 and unreserved paths, path
// normalisation) are not the shape of an MTurk call (always POST /, no query)
// but the signer is generic and passes them too, so they run as well.
enum class Kind { post_or_headers, get_query_or_path };
struct SuiteCase {
  const char* folder;  // relative to the suite; the files are FOLDER/NAME.*
  Kind kind;
  const char* why;
};
const SuiteCase suite_cases[] = {
    {"get-header-key-duplicate", Kind::post_or_headers, "repeated header"},
    {"get-header-value-multiline", Kind::post_or_headers, "folded header value"},
    {"get-header-value-order", Kind::post_or_headers, "repeated header, value order"},
    {"get-header-value-trim", Kind::post_or_headers, "header value spaces"},
    {"get-unreserved", Kind::get_query_or_path, "GET: path encoding"},
    {"get-utf8", Kind::get_query_or_path, "GET: UTF-8 path"},
    {"get-vanilla", Kind::get_query_or_path, "GET"},
    {"get-vanilla-empty-query-key", Kind::get_query_or_path, "GET: query"},
    {"get-vanilla-query", Kind::get_query_or_path, "GET: query"},
    {"get-vanilla-query-order-key", Kind::get_query_or_path, "GET: query order"},
    {"get-vanilla-query-order-key-case", Kind::get_query_or_path, "GET: query order"},
    {"get-vanilla-query-order-value", Kind::get_query_or_path, "GET: query order"},
    {"get-vanilla-query-unreserved", Kind::get_query_or_path, "GET: query encoding"},
    {"get-vanilla-utf8-query", Kind::get_query_or_path, "GET: UTF-8 query"},
    {"normalize-path/get-relative", Kind::get_query_or_path, "path normalisation"},
    {"normalize-path/get-relative-relative", Kind::get_query_or_path, "path normalisation"},
    {"normalize-path/get-slash", Kind::get_query_or_path, "path normalisation"},
    {"normalize-path/get-slash-dot-slash", Kind::get_query_or_path, "path normalisation"},
    {"normalize-path/get-slash-pointless-dot", Kind::get_query_or_path, "path normalisation"},
    {"normalize-path/get-slashes", Kind::get_query_or_path, "path normalisation"},
    {"normalize-path/get-space", Kind::get_query_or_path, "path normalisation"},
    {"post-header-key-case", Kind::post_or_headers, "POST"},
    {"post-header-key-sort", Kind::post_or_headers, "POST"},
    {"post-header-value-case", Kind::post_or_headers, "POST"},
    {"post-sts-token/post-sts-header-after", Kind::post_or_headers,
     "POST, session token added after signing"},
    {"post-sts-token/post-sts-header-before", Kind::post_or_headers, "POST, session token signed"},
    {"post-vanilla", Kind::post_or_headers, "POST"},
    {"post-vanilla-empty-query-value", Kind::post_or_headers, "POST with a query"},
    {"post-vanilla-query", Kind::post_or_headers, "POST with a query"},
    {"post-x-www-form-urlencoded", Kind::post_or_headers, "POST with a body"},
    {"post-x-www-form-urlencoded-parameters", Kind::post_or_headers, "POST with a body"},
};

std::string read_file(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  if (!in) throw std::runtime_error("cannot read " + p.string());
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// The suite's .req: "METHOD TARGET HTTP/1.1" (the target may hold a space:
// get-space), header lines, continuation lines starting with a blank joined
// to the header before with '\n' as they stand, a blank line, the body.
Request parse_req(const std::string& text) {
  std::vector<std::string> lines;
  std::size_t pos = 0;
  std::string body;
  while (pos <= text.size()) {
    std::size_t end = text.find('\n', pos);
    if (end == std::string::npos) end = text.size();
    std::string line = text.substr(pos, end - pos);
    if (!line.empty() && line.back() == '\r') line.pop_back();
    pos = end + 1;
    if (line.empty() && !lines.empty()) {
      if (pos < text.size()) body = text.substr(pos);
      break;
    }
    lines.push_back(line);
  }
  REQUIRE(!lines.empty());
  Request r;
  const std::string& request_line = lines.front();
  const std::size_t first_space = request_line.find(' ');
  const std::size_t last_space = request_line.rfind(' ');
  REQUIRE(first_space != last_space);
  r.method = request_line.substr(0, first_space);
  const std::string target = request_line.substr(first_space + 1, last_space - first_space - 1);
  const std::size_t question = target.find('?');
  r.path = target.substr(0, question);
  if (question != std::string::npos) r.query = target.substr(question + 1);
  for (std::size_t i = 1; i < lines.size(); ++i) {
    const std::string& line = lines[i];
    if (line.front() == ' ' || line.front() == '\t') {
      REQUIRE(!r.headers.empty());
      r.headers.back().value += "\n" + line;
      continue;
    }
    const std::size_t colon = line.find(':');
    REQUIRE(colon != std::string::npos);
    r.headers.push_back({line.substr(0, colon), line.substr(colon + 1)});
  }
  r.body = body;
  return r;
}

// The request as the suite's .sreq writes it: the Authorization header with a
// space after the colon, the others as they came.
std::string serialise(const Request& r) {
  std::string s = r.method + " " + r.path + (r.query.empty() ? "" : "?" + r.query) + " HTTP/1.1";
  for (const Header& h : r.headers)
    s += "\n" + h.name + (h.name == "Authorization" ? ": " : ":") + h.value;
  if (!r.body.empty()) s += "\n\n" + r.body;
  return s;
}

struct Files {
  std::string req, creq, sts, authz, sreq;
};

Files case_files(const std::string& folder) {
  const fs::path dir = suite_dir / folder;
  const std::string name = dir.filename().string();
  return {read_file(dir / (name + ".req")), read_file(dir / (name + ".creq")),
          read_file(dir / (name + ".sts")), read_file(dir / (name + ".authz")),
          read_file(dir / (name + ".sreq"))};
}

// Every step byte for byte, then the signed request.
void check_case(const SuiteCase& c) {
  INFO("suite case " << c.folder << " (" << c.why << ")");
  const Files f = case_files(c.folder);
  const Request request = parse_req(f.req);
  const std::string_view folder = c.folder;
  const bool token_after = folder == "post-sts-token/post-sts-header-after";
  Credentials credentials = suite_credentials;
  if (folder == "post-sts-token/post-sts-header-before")
    credentials.session_token = suite_session_token;

  const std::string creq = canonical_request(request);
  CHECK(creq == f.creq);
  const std::string sts = string_to_sign(creq, suite_scope, suite_time);
  CHECK(sts == f.sts);
  CHECK(authorization_header(request, credentials, suite_scope, suite_time) == f.authz);

  Request signed_request = request;
  sign(signed_request, credentials, suite_scope, suite_time);
  if (token_after) {
    // The token goes on after the signature, unsigned: before Authorization,
    // as the .sreq has it.
    REQUIRE(signed_request.headers.back().name == "Authorization");
    signed_request.headers.insert(signed_request.headers.end() - 1,
                                  {"X-Amz-Security-Token", suite_session_token});
  }
  CHECK(serialise(signed_request) == f.sreq);
}

// Every folder below the suite that holds NAME/NAME.req, as "a/b" paths.
std::set<std::string> folders_on_disk() {
  std::set<std::string> found;
  for (const auto& entry : fs::recursive_directory_iterator(suite_dir)) {
    if (!entry.is_regular_file() || entry.path().extension() != ".req") continue;
    found.insert(fs::relative(entry.path().parent_path(), suite_dir).generic_string());
  }
  return found;
}

const Credentials mturk_credentials{"AKIDEXAMPLE", "wJalrXUtnFEMI/K7MDENG+bPxRfiCYEXAMPLEKEY", ""};
const Scope mturk_scope{"us-east-1", "mturk-requester"};

Request get_account_balance() {
  return {"POST",
          "/",
          "",
          {{"Host", "mturk-requester-sandbox.us-east-1.amazonaws.com"},
           {"X-Amz-Target", "MTurkRequesterServiceV20170117.GetAccountBalance"},
           {"Content-Type", "application/x-amz-json-1.1"}},
          "{}"};
}

std::string header(const Request& r, std::string_view name) {
  std::string value;
  int seen = 0;
  for (const Header& h : r.headers) {
    if (h.name != name) continue;
    value = h.value;
    ++seen;
  }
  REQUIRE(seen == 1);
  return value;
}

}  // namespace

TEST_CASE("sigv4 suite: every folder of the suite is in the test's table", "[mturk][sigv4]") {
  INFO("suite at " << suite_dir.string());
  REQUIRE(fs::is_directory(suite_dir));
  std::set<std::string> listed;
  for (const SuiteCase& c : suite_cases) listed.insert(c.folder);
  CHECK(folders_on_disk() == listed);
}

TEST_CASE("sigv4 suite: the cases of POST requests and headers (the issue's)", "[mturk][sigv4]") {
  int ran = 0;
  for (const SuiteCase& c : suite_cases)
    if (c.kind == Kind::post_or_headers) check_case(c), ++ran;
  CHECK(ran == 14);
}

TEST_CASE("sigv4 suite: the GET, query and path cases pass too", "[mturk][sigv4]") {
  int ran = 0;
  for (const SuiteCase& c : suite_cases)
    if (c.kind == Kind::get_query_or_path) check_case(c), ++ran;
  CHECK(ran == 17);
}

TEST_CASE("sigv4: an MTurk call, GetAccountBalance, signed as botocore signs it",
          "[mturk][sigv4]") {
  Request r = get_account_balance();
  sign(r, mturk_credentials, mturk_scope, suite_time);
  CHECK(canonical_request(r) ==
        "POST\n/\n\n"
        "content-type:application/x-amz-json-1.1\n"
        "host:mturk-requester-sandbox.us-east-1.amazonaws.com\n"
        "x-amz-date:20150830T123600Z\n"
        "x-amz-target:MTurkRequesterServiceV20170117.GetAccountBalance\n\n"
        "content-type;host;x-amz-date;x-amz-target\n"
        "44136fa355b3678a1146ad16f7e8649e94fb4fc21fe77e8310c060f61caaff8a");  // SHA-256 of "{}"
  CHECK(r.headers.size() == 5);
  CHECK(header(r, "X-Amz-Date") == "20150830T123600Z");
  // botocore 1.43's SigV4Auth over the same request and time.
  CHECK(header(r, "Authorization") ==
        "AWS4-HMAC-SHA256 Credential=AKIDEXAMPLE/20150830/us-east-1/mturk-requester/aws4_request, "
        "SignedHeaders=content-type;host;x-amz-date;x-amz-target, "
        "Signature=5dbbe141fc99b1cd8a6f9ae0ded73fc452d676d05b04e2630ddeaccf38e89c4d");
  CHECK(r.body == "{}");

  SECTION("signing again changes nothing") {
    Request again = r;
    sign(again, mturk_credentials, mturk_scope, suite_time);
    CHECK(serialise(again) == serialise(r));
  }
  SECTION("a later time replaces the date and the signature, adds no header") {
    Request later = r;
    sign(later, mturk_credentials, mturk_scope, "20150830T123700Z");
    CHECK(later.headers.size() == 5);
    CHECK(header(later, "X-Amz-Date") == "20150830T123700Z");
    CHECK(header(later, "Authorization") != header(r, "Authorization"));
  }
  SECTION("another body, another signature") {
    Request other = get_account_balance();
    other.body = "{ }";
    sign(other, mturk_credentials, mturk_scope, suite_time);
    CHECK(header(other, "Authorization") != header(r, "Authorization"));
  }
}

TEST_CASE("sigv4: an MTurk call with a session token signs X-Amz-Security-Token",
          "[mturk][sigv4]") {
  Credentials temporary = mturk_credentials;
  temporary.session_token = suite_session_token;
  Request r = get_account_balance();
  sign(r, temporary, mturk_scope, suite_time);
  CHECK(r.headers.size() == 6);
  CHECK(header(r, "X-Amz-Security-Token") == suite_session_token);
  // botocore 1.43's SigV4Auth with the same temporary credentials.
  CHECK(header(r, "Authorization") ==
        "AWS4-HMAC-SHA256 Credential=AKIDEXAMPLE/20150830/us-east-1/mturk-requester/aws4_request, "
        "SignedHeaders=content-type;host;x-amz-date;x-amz-security-token;x-amz-target, "
        "Signature=486a56d9165698600e2ee46af05b3ac1ce55023d4a35a4379be30420179aabd5");
}

TEST_CASE("sigv4: query and path encoding beyond the suite", "[mturk][sigv4]") {
  Request r{"GET", "/", "", {{"Host", "example.amazonaws.com"}}, ""};
  const auto second_line = [&r] {
    const std::string c = canonical_request(r);
    const std::size_t a = c.find('\n') + 1;
    return c.substr(a, c.find('\n', a) - a);
  };
  const auto third_line = [&r] {
    const std::string c = canonical_request(r);
    const std::size_t a = c.find('\n', c.find('\n') + 1) + 1;
    return c.substr(a, c.find('\n', a) - a);
  };
  r.query = "b=x%20y&a=1+2&c=%2f&d";
  CHECK(third_line() == "a=1%2B2&b=x%20y&c=%2F&d=");
  r.query = "a-b=1&a=2";  // by name first: "a" before "a-b"
  CHECK(third_line() == "a=2&a-b=1");
  r.query = "k=%zz&&k=100%";  // a stray '%' is a literal percent sign
  CHECK(third_line() == "k=%25zz&k=100%25");
  r.query = "";
  r.path = "/a%20b/c";  // already encoded: encoded again, as AWS does for all but S3
  CHECK(second_line() == "/a%2520b/c");
  r.path = "/a/b/../c/./d";
  CHECK(second_line() == "/a/c/d");
  r.path = "";
  CHECK(second_line() == "/");
}

TEST_CASE("sigv4: header values are trimmed and blanks collapsed, names any case",
          "[mturk][sigv4]") {
  const Request r{"POST",
                  "/",
                  "",
                  {{"HOST", " example.amazonaws.com "},
                   {"x-Amz-Target", "\t a \t\t b  "},
                   {"X-Empty", ""},
                   {"x-amz-target", "c"},
                   {"Authorization", "left out"}},
                  ""};
  const std::string c = canonical_request(r);
  CHECK(c.find("host:example.amazonaws.com\nx-amz-target:a b,c\nx-empty:\n\n"
               "host;x-amz-target;x-empty\n") != std::string::npos);
}

TEST_CASE("sigv4: bad input is refused, and no error text holds a secret", "[mturk][sigv4]") {
  Credentials temporary = mturk_credentials;
  temporary.session_token = suite_session_token;
  const auto refused = [&temporary](Request r, std::string_view time, const Scope& scope) {
    const Request before = r;
    try {
      sign(r, temporary, scope, time);
    } catch (const std::invalid_argument& e) {
      std::string what = e.what();
      CHECK(what.rfind("SigV4: ", 0) == 0);
      CHECK(what.find(mturk_credentials.secret_access_key) == std::string::npos);
      CHECK(what.find(suite_session_token) == std::string::npos);
      CHECK(serialise(r) == serialise(before));  // untouched
      return what;
    }
    FAIL("not refused");
    return std::string();
  };
  const Request good = get_account_balance();
  CHECK(refused(good, "2015-08-30T12:36:00Z", mturk_scope).find("YYYYMMDDTHHMMSSZ") !=
        std::string::npos);
  CHECK(refused(good, "20150830T123600", mturk_scope).find("time") != std::string::npos);
  CHECK(refused(good, suite_time, Scope{"", "mturk-requester"}).find("region") !=
        std::string::npos);

  Request no_host = good;
  no_host.headers.erase(no_host.headers.begin());
  CHECK(refused(no_host, suite_time, mturk_scope).find("Host") != std::string::npos);

  Request relative = good;
  relative.path = "relative";
  CHECK(refused(relative, suite_time, mturk_scope).find("path") != std::string::npos);

  Request bad_name = good;
  bad_name.headers.push_back({"X Bad", temporary.secret_access_key});
  CHECK(refused(bad_name, suite_time, mturk_scope).find("header name") != std::string::npos);

  temporary.secret_access_key.clear();
  CHECK(refused(good, suite_time, mturk_scope).find("secret access key is empty") !=
        std::string::npos);
}

TEST_CASE("sigv4: amz_time formats UTC to the second", "[mturk][sigv4]") {
  using namespace std::chrono;
  const sys_seconds suite_instant{seconds{1440938160}};  // 2015-08-30 12:36:00 UTC
  CHECK(amz_time(suite_instant) == "20150830T123600Z");
  CHECK(amz_time(suite_instant + milliseconds{999}) == "20150830T123600Z");
  CHECK(amz_time(sys_days{2024y / February / 29} + hours{23} + minutes{59} + seconds{59}) ==
        "20240229T235959Z");
  CHECK(amz_time(sys_seconds{seconds{0}}) == "19700101T000000Z");
}
