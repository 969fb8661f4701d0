// The MTurk test double checked over raw HTTP: requests signed here with
// sigv4.hpp (or deliberately not), sent on real loopback connections, and
// the double's state read back through its snapshots. What the double must
// get right for the client's tests to mean anything: the signature check and
// its refusals, the API's shapes and errors, the state machine of HITs and
// assignments, idempotent tokens, and the faults (errors, stalls).
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <boost/asio/connect.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <catch2/catch.hpp>
#include <chrono>
#include <cstdio>
#include <optional>
#include <string>
#include <thread>

#include "server/mturk/sigv4.hpp"
#include "tests/mturk/fake_mturk.hpp"

namespace {

namespace net = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
using tcp = net::ip::tcp;
using json = nlohmann::json;
using namespace std::chrono_literals;
namespace sigv4 = crowddrone::server::mturk;
using fake_mturk::FakeMturk;

const fake_mturk::Options defaults;
const sigv4::Credentials good{defaults.access_key_id, defaults.secret_access_key, ""};
const std::string mismatch = "The request signature we calculated does not match";

struct Reply {
  int status = 0;  // 0: no answer (see error)
  json body;
  std::string request_id;
  std::string error;  // "timeout", or the error that ended the connection
};

// How a test wants its request built.
struct Signing {
  sigv4::Credentials credentials = good;
  sigv4::Scope scope{"us-east-1", "mturk-requester"};
  std::chrono::system_clock::time_point at = std::chrono::system_clock::now();
  bool sign = true;
};

// A signed API call, the way the AWS SDKs send it: Host, Content-Type and
// X-Amz-Target signed along with X-Amz-Date (and the token when there is one).
http::request<http::string_body> api_request(unsigned short port, const std::string& operation,
                                             const json& body, const Signing& s = {}) {
  sigv4::Request r;
  r.method = "POST";
  r.path = "/";
  r.headers = {{"Host", "127.0.0.1:" + std::to_string(port)},
               {"Content-Type", "application/x-amz-json-1.1"},
               {"X-Amz-Target", "MTurkRequesterServiceV20170117." + operation}};
  r.body = body.dump();
  if (s.sign) sigv4::sign(r, s.credentials, s.scope, sigv4::amz_time(s.at));
  http::request<http::string_body> req{http::verb::post, "/", 11};
  for (const auto& h : r.headers) req.insert(h.name, h.value);
  req.body() = r.body;
  req.prepare_payload();
  return req;
}

// One kept-alive connection to the double.
class Connection {
 public:
  explicit Connection(unsigned short port) : stream_(io_) {
    stream_.connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), port));
  }

  Reply send(const http::request<http::string_body>& req,
             std::chrono::milliseconds limit = 5000ms) {
    http::write(stream_, req);
    return read(limit);
  }

  // The next response within `limit`; error "timeout" when none came.
  Reply read(std::chrono::milliseconds limit = 5000ms) {
    http::response<http::string_body> res;
    bool done = false;
    boost::system::error_code ec;
    http::async_read(stream_, buffer_, res, [&](boost::system::error_code e, std::size_t) {
      ec = e;
      done = true;
    });
    io_.restart();
    io_.run_for(limit);
    Reply r;
    if (!done) {
      stream_.socket().cancel();
      io_.restart();
      io_.run();
      r.error = "timeout";
      return r;
    }
    if (ec) {
      r.error = ec.message();
      return r;
    }
    r.status = static_cast<int>(res.result_int());
    r.request_id = std::string(res["x-amzn-RequestId"]);
    r.body = json::parse(res.body(), nullptr, false);
    return r;
  }

  void write_raw(const std::string& bytes) { net::write(stream_.socket(), net::buffer(bytes)); }

 private:
  net::io_context io_;
  beast::tcp_stream stream_;
  beast::flat_buffer buffer_;
};

Reply call(const FakeMturk& fake, const std::string& operation, const json& body = json::object(),
           const Signing& s = {}) {
  Connection c(fake.port());
  return c.send(api_request(fake.port(), operation, body, s));
}

// A GET or POST to the unsigned control routes.
Reply control(const FakeMturk& fake, http::verb verb, const std::string& path,
              const json& body = json::object()) {
  http::request<http::string_body> req{verb, path, 11};
  req.set(http::field::host, "127.0.0.1");
  req.set(http::field::content_type, "application/json");
  if (verb == http::verb::post) req.body() = body.dump();
  req.prepare_payload();
  Connection c(fake.port());
  return c.send(req);
}

std::string external_question(const std::string& url = "https://example.org/study?x=1&amp;y=2",
                              int height = 800) {
  return "<ExternalQuestion xmlns=\"http://mechanicalturk.amazonaws.com/"
         "AWSMechanicalTurkDataSchemas/2006-07-14/ExternalQuestion.xsd\"><ExternalURL>" +
         url + "</ExternalURL><FrameHeight>" + std::to_string(height) +
         "</FrameHeight></ExternalQuestion>";
}

json hit_request(int max_assignments = 2, const std::string& reward = "1.50") {
  return {{"MaxAssignments", max_assignments},
          {"LifetimeInSeconds", 3600},
          {"AssignmentDurationInSeconds", 600},
          {"AutoApprovalDelayInSeconds", 86400},
          {"Reward", reward},
          {"Title", "Fly a drone together"},
          {"Description", "Steer a simulated quadcopter with other workers."},
          {"Keywords", "drone, game"},
          {"Question", external_question()}};
}

std::string create_hit(const FakeMturk& fake, const json& request = hit_request()) {
  const Reply r = call(fake, "CreateHIT", request);
  REQUIRE(r.status == 200);
  return r.body["HIT"]["HITId"].get<std::string>();
}

bool contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

std::string message_of(const Reply& r) {
  if (r.body.contains("Message")) return r.body["Message"].get<std::string>();
  return r.body.value("message", "");
}

}  // namespace

TEST_CASE("a signed call is answered with the API's JSON and a request id", "[mturk][fake]") {
  FakeMturk fake;
  CHECK(fake.endpoint() == "http://127.0.0.1:" + std::to_string(fake.port()));
  const Reply r = call(fake, "GetAccountBalance");
  REQUIRE(r.status == 200);
  CHECK(r.body == json{{"AvailableBalance", "10000.00"}, {"OnHoldBalance", "0.00"}});
  CHECK(r.request_id.size() == 36);
  CHECK(fake.calls().at("GetAccountBalance") == 1);
  CHECK(fake.refused_signatures() == 0);
}

TEST_CASE("signatures are refused with AWS's error types, never echoing the secret",
          "[mturk][fake]") {
  FakeMturk fake;
  const unsigned short port = fake.port();
  auto refused = [&](const Reply& r, const std::string& type, const std::string& message) {
    CHECK(r.status == 400);
    CHECK(r.body.value("__type", "") == type);
    CHECK(contains(r.body.value("message", ""), message));  // AWS's lowercase "message"
    CHECK_FALSE(contains(r.body.dump(), defaults.secret_access_key));
    CHECK(r.request_id.size() == 36);
  };
  Signing s;

  SECTION("a wrong secret") {
    s.credentials.secret_access_key = "not/the/secret";
    refused(call(fake, "GetAccountBalance", json::object(), s), "InvalidSignatureException",
            mismatch);
  }
  SECTION("a wrong access key") {
    s.credentials.access_key_id = "AKIDSOMEONEELSE";
    refused(call(fake, "GetAccountBalance", json::object(), s), "UnrecognizedClientException",
            "The security token included in the request is invalid.");
  }
  SECTION("no Authorization") {
    s.sign = false;
    refused(call(fake, "GetAccountBalance", json::object(), s),
            "MissingAuthenticationTokenException", "Missing Authentication Token");
  }
  SECTION("an Authorization without a Signature") {
    auto req = api_request(port, "GetAccountBalance", json::object());
    const std::string auth(req[http::field::authorization]);
    req.set(http::field::authorization, auth.substr(0, auth.find(", Signature=")));
    Connection c(port);
    refused(c.send(req), "IncompleteSignatureException", "requires 'Signature' parameter");
  }
  SECTION("signed 20 minutes ago, or 20 minutes ahead") {
    s.at = std::chrono::system_clock::now() - 20min;
    refused(call(fake, "GetAccountBalance", json::object(), s), "InvalidSignatureException",
            "Signature expired: " + sigv4::amz_time(s.at) + " is now earlier than");
    s.at = std::chrono::system_clock::now() + 20min;
    refused(call(fake, "GetAccountBalance", json::object(), s), "InvalidSignatureException",
            "Signature not yet current");
  }
  SECTION("another region or service") {
    s.scope.region = "us-west-2";
    refused(call(fake, "GetAccountBalance", json::object(), s), "InvalidSignatureException",
            "Credential should be scoped to a valid region, not 'us-west-2'");
    s.scope = {"us-east-1", "sqs"};
    refused(call(fake, "GetAccountBalance", json::object(), s), "InvalidSignatureException",
            "Credential should be scoped to correct service: 'mturk-requester'");
  }
  SECTION("a body changed after signing") {
    auto req = api_request(port, "GetHIT", {{"HITId", "A"}});
    req.body() = json{{"HITId", "B"}}.dump();
    req.prepare_payload();
    Connection c(port);
    refused(c.send(req), "InvalidSignatureException", mismatch);
  }
  SECTION("a signed header changed after signing") {
    auto req = api_request(port, "GetAccountBalance", json::object());
    req.set("X-Amz-Target", "MTurkRequesterServiceV20170117.ListHITs");
    Connection c(port);
    refused(c.send(req), "InvalidSignatureException", mismatch);
  }
  SECTION("Host not among the signed headers") {
    sigv4::Request r{"POST", "/", "", {{"Content-Type", "application/x-amz-json-1.1"}}, "{}"};
    // The signer insists on a Host: sign with one, then send the header list without it.
    r.headers.push_back({"Host", "127.0.0.1"});
    sigv4::sign(r, good, {"us-east-1", "mturk-requester"}, sigv4::amz_time(s.at));
    http::request<http::string_body> req{http::verb::post, "/", 11};
    for (const auto& h : r.headers) req.set(h.name, h.value);
    std::string auth(req[http::field::authorization]);
    const std::string from = "SignedHeaders=content-type;host;x-amz-date";
    REQUIRE(contains(auth, from));
    auth.replace(auth.find(from), from.size(), "SignedHeaders=content-type;x-amz-date");
    req.set(http::field::authorization, auth);
    req.set("X-Amz-Target", "MTurkRequesterServiceV20170117.GetAccountBalance");
    req.body() = "{}";
    req.prepare_payload();
    Connection c(port);
    refused(c.send(req), "InvalidSignatureException",
            "'Host' or ':authority' must be a 'SignedHeader'");
  }
  CHECK(fake.refused_signatures() >= 1);
  CHECK(fake.calls().begin()->second >= 1);  // refused calls are counted too
}

TEST_CASE("a session token and headers added after signing are accepted", "[mturk][fake]") {
  FakeMturk fake;
  Signing s;
  s.credentials.session_token = "FQoGZXIvYXdzEJr//////////wEaDFakeSessionToken==";
  auto req = api_request(fake.port(), "GetAccountBalance", json::object(), s);
  CHECK(contains(std::string(req[http::field::authorization]), "x-amz-security-token"));
  req.set(http::field::user_agent, "fake-mturk-test/1");  // not signed, as the SDKs leave it
  req.set("amz-sdk-invocation-id", "1234");
  Connection c(fake.port());
  const Reply r = c.send(req);
  CHECK(r.status == 200);
  CHECK(fake.refused_signatures() == 0);
}

TEST_CASE("unknown operations, bad JSON, missing or mistyped parameters, too large a body",
          "[mturk][fake]") {
  FakeMturk fake;
  const unsigned short port = fake.port();
  Reply r = call(fake, "LaunchRocket");
  CHECK(r.status == 400);
  CHECK(r.body["__type"] == "UnknownOperationException");

  auto req = api_request(port, "GetHIT", json::object());
  {
    sigv4::Request s{"POST",
                     "/",
                     "",
                     {{"Host", "127.0.0.1:" + std::to_string(port)},
                      {"Content-Type", "application/x-amz-json-1.1"},
                      {"X-Amz-Target", "MTurkRequesterServiceV20170117.GetHIT"}},
                     "{not json"};
    sigv4::sign(s, good, {"us-east-1", "mturk-requester"},
                sigv4::amz_time(std::chrono::system_clock::now()));
    http::request<http::string_body> bad{http::verb::post, "/", 11};
    for (const auto& h : s.headers) bad.set(h.name, h.value);
    bad.body() = s.body;
    bad.prepare_payload();
    Connection c(port);
    r = c.send(bad);
    CHECK(r.status == 400);
    CHECK(r.body["__type"] == "SerializationException");
  }

  r = call(fake, "GetHIT");
  CHECK(r.status == 400);
  CHECK(r.body["__type"] == "RequestError");
  CHECK(contains(r.body["Message"], "missing the required parameter HITId"));
  CHECK(r.body["TurkErrorCode"] == "AWS.MechanicalTurk.MissingParameters");

  json h = hit_request();
  h["MaxAssignments"] = "two";
  r = call(fake, "CreateHIT", h);
  CHECK(r.status == 400);
  CHECK(r.body["__type"] == "SerializationException");

  r = call(fake, "GetHIT", {{"HITId", "NOPE"}});
  CHECK(r.body["__type"] == "RequestError");
  CHECK(contains(r.body["Message"], "Hit NOPE does not exist. ("));  // MTurk's stamp follows

  // More than 1 MiB: refused on its Content-Length, before the body is read.
  Connection c(port);
  c.write_raw(
      "POST / HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/x-amz-json-1.1\r\n"
      "Content-Length: 1048577\r\n\r\n");
  r = c.read();
  CHECK(r.status == 413);
}

TEST_CASE("a HIT's life: create, accept, submit, list, approve, a bonus once per token, delete",
          "[mturk][fake]") {
  FakeMturk fake;
  Reply r = call(fake, "CreateHIT", hit_request(2, "1.50"));
  REQUIRE(r.status == 200);
  const json hit = r.body["HIT"];
  const std::string id = hit["HITId"];
  CHECK(id.size() == 30);
  CHECK(hit["HITStatus"] == "Assignable");
  CHECK(hit["Reward"] == "1.50");
  CHECK(hit["MaxAssignments"] == 2);
  CHECK(hit["CreationTime"].is_number());
  CHECK(hit["Expiration"].get<double>() - hit["CreationTime"].get<double>() == Approx(3600));
  CHECK(hit["NumberOfAssignmentsAvailable"] == 2);
  CHECK(fake.balance_usd() == Approx(10000 - 1.5 * 2 * 1.2));

  const std::string a1 = fake.accept(id, "AWORKER1");
  CHECK_THROWS_AS(fake.accept(id, "AWORKER1"), std::runtime_error);  // one assignment per worker
  const std::string a2 = fake.accept(id, "AWORKER2");
  CHECK_THROWS_AS(fake.accept(id, "AWORKER3"), std::runtime_error);  // full
  CHECK(fake.hits().at(0).status == "Unassignable");

  // Being worked on: not listed yet.
  r = call(fake, "ListAssignmentsForHIT", {{"HITId", id}});
  CHECK(r.body["NumResults"] == 0);
  fake.submit(a1, "<QuestionFormAnswers><Answer>done</Answer></QuestionFormAnswers>");
  CHECK_THROWS_AS(fake.submit(a1), std::runtime_error);  // already submitted
  r = call(fake, "ListAssignmentsForHIT", {{"HITId", id}});
  REQUIRE(r.body["NumResults"] == 1);
  const json a = r.body["Assignments"][0];
  CHECK(a["AssignmentId"] == a1);
  CHECK(a["WorkerId"] == "AWORKER1");
  CHECK(a["AssignmentStatus"] == "Submitted");
  CHECK(a["Answer"] == "<QuestionFormAnswers><Answer>done</Answer></QuestionFormAnswers>");
  CHECK(a["AutoApprovalTime"].get<double>() - a["SubmitTime"].get<double>() == Approx(86400));

  r = call(fake, "GetAssignment", {{"AssignmentId", a1}});
  CHECK(r.body["Assignment"]["AssignmentId"] == a1);
  CHECK(r.body["HIT"]["HITId"] == id);

  // A bonus before approval is fine (Submitted); the same token again pays nothing.
  const json bonus = {{"WorkerId", "AWORKER1"},
                      {"AssignmentId", a1},
                      {"BonusAmount", "0.75"},
                      {"Reason", "Waited in the lobby"},
                      {"UniqueRequestToken", "pay-A1-wait"}};
  r = call(fake, "SendBonus", bonus);
  CHECK(r.status == 200);
  const std::string first_request = r.request_id;
  r = call(fake, "SendBonus", bonus);
  CHECK(r.status == 400);
  CHECK(r.body["__type"] == "RequestError");
  CHECK(contains(r.body["Message"], "UniqueRequestToken"));
  CHECK(contains(r.body["Message"], first_request));
  REQUIRE(fake.bonuses().size() == 1);
  CHECK(fake.bonuses()[0].amount == "0.75");
  CHECK(fake.bonuses()[0].token == "pay-A1-wait");
  CHECK(fake.balance_usd() == Approx(10000 - 3.6 - 0.75 * 1.2));

  json wrong_worker = bonus;
  wrong_worker["WorkerId"] = "AWORKER2";
  wrong_worker.erase("UniqueRequestToken");
  CHECK(call(fake, "SendBonus", wrong_worker).body["__type"] == "RequestError");

  r = call(fake, "ApproveAssignment", {{"AssignmentId", a1}, {"RequesterFeedback", "Thanks"}});
  CHECK(r.status == 200);
  r = call(fake, "ApproveAssignment", {{"AssignmentId", a1}});
  CHECK(contains(r.body["Message"], "This operation can be called with a status of: Submitted"));

  r = call(fake, "ListBonusPayments", {{"HITId", id}});
  REQUIRE(r.body["NumResults"] == 1);
  CHECK(r.body["BonusPayments"][0]["BonusAmount"] == "0.75");
  CHECK(r.body["BonusPayments"][0]["GrantTime"].is_number());
  CHECK(call(fake, "ListBonusPayments", {{"AssignmentId", a1}}).body["NumResults"] == 1);

  // Not deletable while someone works on it, nor while a submission awaits review.
  r = call(fake, "DeleteHIT", {{"HITId", id}});
  CHECK(contains(r.body["Message"], "This HIT is currently in the state 'Unassignable'"));
  fake.submit(a2);
  r = call(fake, "DeleteHIT", {{"HITId", id}});
  CHECK(r.body["__type"] == "RequestError");
  r = call(fake, "RejectAssignment", {{"AssignmentId", a2}, {"RequesterFeedback", "No flight"}});
  CHECK(r.status == 200);
  r = call(fake, "DeleteHIT", {{"HITId", id}});
  CHECK(r.status == 200);
  CHECK(fake.hits().at(0).status == "Disposed");
  CHECK(call(fake, "ListHITs").body["NumResults"] == 0);
  CHECK(call(fake, "GetHIT", {{"HITId", id}}).body["HIT"]["HITStatus"] == "Disposed");

  const auto as = fake.assignments();
  REQUIRE(as.size() == 2);
  CHECK(as[0].status == "Approved");
  CHECK(as[0].feedback == "Thanks");
  CHECK(as[1].status == "Rejected");
}

TEST_CASE("reject, approve over a rejection, and the AssignmentStatuses filter", "[mturk][fake]") {
  FakeMturk fake;
  const std::string id = create_hit(fake, hit_request(3));
  std::vector<std::string> as;
  for (const char* w : {"AW1", "AW2", "AW3"}) {
    as.push_back(fake.accept(id, w));
    fake.submit(as.back());
  }
  CHECK(call(fake, "RejectAssignment", {{"AssignmentId", as[0]}}).body["TurkErrorCode"] ==
        "AWS.MechanicalTurk.MissingParameters");  // the feedback is required
  CHECK(call(fake, "RejectAssignment", {{"AssignmentId", as[0]}, {"RequesterFeedback", "x"}})
            .status == 200);
  CHECK(call(fake, "ApproveAssignment", {{"AssignmentId", as[1]}}).status == 200);
  CHECK(call(fake, "ApproveAssignment", {{"AssignmentId", as[0]}}).status == 400);
  Reply r = call(fake, "ListAssignmentsForHIT",
                 {{"HITId", id}, {"AssignmentStatuses", {"Rejected", "Submitted"}}});
  CHECK(r.body["NumResults"] == 2);
  CHECK(call(fake, "ApproveAssignment", {{"AssignmentId", as[0]}, {"OverrideRejection", true}})
            .status == 200);
  r = call(fake, "ListAssignmentsForHIT", {{"HITId", id}, {"AssignmentStatuses", {"Approved"}}});
  CHECK(r.body["NumResults"] == 2);
  CHECK(r.body["Assignments"][0]["ApprovalTime"].is_number());
  r = call(fake, "ListAssignmentsForHIT", {{"HITId", id}, {"AssignmentStatuses", {"Accepted"}}});
  CHECK(r.body["__type"] == "RequestError");
}

TEST_CASE("ListHITs paginates with an opaque NextToken", "[mturk][fake]") {
  FakeMturk fake;
  std::set<std::string> created;
  for (int i = 0; i < 5; ++i) created.insert(create_hit(fake));
  std::set<std::string> seen;
  json req = {{"MaxResults", 2}};
  int pages = 0;
  for (;;) {
    const Reply r = call(fake, "ListHITs", req);
    REQUIRE(r.status == 200);
    ++pages;
    CHECK(r.body["NumResults"] == r.body["HITs"].size());
    for (const json& h : r.body["HITs"]) seen.insert(h["HITId"].get<std::string>());
    if (!r.body.contains("NextToken")) break;
    req["NextToken"] = r.body["NextToken"];
  }
  CHECK(pages == 3);
  CHECK(seen == created);
  CHECK(call(fake, "ListHITs").body["NumResults"] == 5);  // the default page is 10
  CHECK(call(fake, "ListHITs", {{"MaxResults", 0}}).body["__type"] == "RequestError");
  CHECK(call(fake, "ListHITs", {{"NextToken", "forged"}}).body["__type"] == "RequestError");
}

TEST_CASE("CreateHIT checks the ExternalQuestion, the ranges, the token and the funds",
          "[mturk][fake]") {
  fake_mturk::Options o;
  o.balance_usd = 5.0;
  FakeMturk fake(o);
  auto refused = [&](const json& request, const std::string& message) {
    Reply r = call(fake, "CreateHIT", request);
    CHECK(r.status == 400);
    CHECK(r.body.value("__type", "") == "RequestError");
    CHECK(contains(message_of(r), message));
    return r;
  };
  json h = hit_request(1, "1.00");
  h["Question"] = external_question("http://example.org/");
  CHECK(refused(h, "https://").body["TurkErrorCode"] ==
        "AWS.MechanicalTurk.ParameterValidationError");
  h["Question"] = external_question("https://example.org/?a=1&b=2");
  refused(h, "&amp;");
  h["Question"] =
      "<ExternalQuestion><ExternalURL>https://example.org/</ExternalURL></ExternalQuestion>";
  refused(h, "FrameHeight");
  h["Question"] = "<HTMLQuestion/>";
  refused(h, "ExternalQuestion");
  h = hit_request(1, "1.00");
  h["LifetimeInSeconds"] = 10;
  refused(h, "LifetimeInSeconds");
  h = hit_request(1, "1.5O");
  refused(h, "Reward");
  h = hit_request(1, "1.00");
  h["QualificationRequirements"] = {{{"QualificationTypeId", "000000000000000000L0"}}};
  refused(h, "Comparator");

  // 1.00 * 2 * 1.2 = 2.40 fits in 5.00; the second one does not.
  h = hit_request(2, "1.00");
  h["UniqueRequestToken"] = "batch-1";
  const std::string first = create_hit(fake, h);
  CHECK(fake.hits().at(0).unique_request_token == "batch-1");
  const Reply r = refused(h, "The HIT with ID \"" + first + "\" already exists");
  CHECK(contains(message_of(r), "batch-1"));
  CHECK(fake.hits().size() == 1);
  h["UniqueRequestToken"] = "batch-2";
  CHECK(create_hit(fake, h) != first);
  h["UniqueRequestToken"] = "batch-3";
  refused(h, "Insufficient funds");
  CHECK(fake.balance_usd() == Approx(5.0 - 2 * 2.4));
  CHECK(call(fake, "GetAccountBalance").body["AvailableBalance"] == "0.20");
}

TEST_CASE("qualifications: DoesNotExist keeps earlier participants out, system ones pass",
          "[mturk][fake]") {
  FakeMturk fake;
  Reply r = call(fake, "CreateQualificationType",
                 {{"Name", "crowddrone-participated"},
                  {"Description", "Took part before"},
                  {"QualificationTypeStatus", "Active"}});
  REQUIRE(r.status == 200);
  const std::string type = r.body["QualificationType"]["QualificationTypeId"];
  CHECK(r.body["QualificationType"]["IsRequestable"] == false);
  CHECK(r.body["QualificationType"]["CreationTime"].is_number());
  r = call(fake, "CreateQualificationType",
           {{"Name", "crowddrone-participated"},
            {"Description", "Again"},
            {"QualificationTypeStatus", "Active"}});
  CHECK(contains(message_of(r), "You have already created a QualificationType with this name."));

  r = call(
      fake, "ListQualificationTypes",
      {{"MustBeRequestable", false}, {"MustBeOwnedByCaller", true}, {"Query", "participated"}});
  REQUIRE(r.body["NumResults"] == 1);
  CHECK(r.body["QualificationTypes"][0]["QualificationTypeId"] == type);
  CHECK(call(fake, "ListQualificationTypes", {{"MustBeRequestable", true}}).body["NumResults"] ==
        0);
  CHECK(call(fake, "ListQualificationTypes").body["__type"] == "RequestError");

  CHECK(call(fake, "AssociateQualificationWithWorker",
             {{"QualificationTypeId", type},
              {"WorkerId", "AVETERAN"},
              {"IntegerValue", 1},
              {"SendNotification", false}})
            .status == 200);
  CHECK(call(fake, "AssociateQualificationWithWorker",
             {{"QualificationTypeId", "NOSUCHTYPE"}, {"WorkerId", "AVETERAN"}})
            .body["__type"] == "RequestError");
  CHECK(fake.qualified_workers().at(type) == std::set<std::string>{"AVETERAN"});

  json h = hit_request(5);
  h["QualificationRequirements"] = {{{"QualificationTypeId", type},
                                     {"Comparator", "DoesNotExist"},
                                     {"ActionsGuarded", "DiscoverPreviewAndAccept"}},
                                    {{"QualificationTypeId", "000000000000000000L0"},
                                     {"Comparator", "GreaterThanOrEqualTo"},
                                     {"IntegerValues", {95}}},
                                    {{"QualificationTypeId", "00000000000000000071"},
                                     {"Comparator", "EqualTo"},
                                     {"LocaleValues", {{{"Country", "US"}}}}}};
  const std::string id = create_hit(fake, h);
  CHECK(fake.hits().at(0).qualification_requirements == h["QualificationRequirements"]);
  CHECK(call(fake, "GetHIT", {{"HITId", id}}).body["HIT"]["QualificationRequirements"] ==
        h["QualificationRequirements"]);
  CHECK_THROWS_AS(fake.accept(id, "AVETERAN"), std::runtime_error);
  CHECK_NOTHROW(fake.accept(id, "ANEWCOMER"));

  h["QualificationRequirements"] = {{{"QualificationTypeId", type}, {"Comparator", "Exists"}}};
  const std::string only_veterans = create_hit(fake, h);
  CHECK_THROWS_AS(fake.accept(only_veterans, "ANEWCOMER"), std::runtime_error);
  CHECK_NOTHROW(fake.accept(only_veterans, "AVETERAN"));
}

TEST_CASE("blocks keep a worker out and from notifications", "[mturk][fake]") {
  FakeMturk fake;
  const std::string id = create_hit(fake, hit_request(3));
  fake.submit(fake.accept(id, "AGOOD"));
  fake.submit(fake.accept(id, "ABAD"));
  CHECK(call(fake, "CreateWorkerBlock", {{"WorkerId", "ABAD"}, {"Reason", "Spam votes"}}).status ==
        200);
  CHECK(call(fake, "CreateWorkerBlock", {{"WorkerId", "ANOREASON"}}).body["__type"] ==
        "RequestError");
  REQUIRE(fake.blocks().size() == 1);
  CHECK(fake.blocks()[0].reason == "Spam votes");
  Reply r = call(fake, "ListWorkerBlocks");
  REQUIRE(r.body["NumResults"] == 1);
  CHECK(r.body["WorkerBlocks"][0] == json{{"WorkerId", "ABAD"}, {"Reason", "Spam votes"}});

  const std::string other = create_hit(fake);
  CHECK_THROWS_AS(fake.accept(other, "ABAD"), std::runtime_error);

  r = call(fake, "NotifyWorkers",
           {{"Subject", "We fly again"},
            {"MessageText", "Tomorrow at 10:00 UTC"},
            {"WorkerIds", {"AGOOD", "ABAD", "ASTRANGER"}}});
  REQUIRE(r.status == 200);
  const json failures = r.body["NotifyWorkersFailureStatuses"];
  REQUIRE(failures.size() == 2);
  CHECK(failures[0]["WorkerId"] == "ABAD");
  CHECK(failures[0]["NotifyWorkersFailureCode"] == "HardFailure");
  CHECK(failures[1]["WorkerId"] == "ASTRANGER");
  REQUIRE(fake.notifications().size() == 1);
  CHECK(fake.notifications()[0].workers == std::vector<std::string>{"AGOOD"});
  CHECK(call(fake, "NotifyWorkers",
             {{"Subject", std::string(201, 's')}, {"MessageText", "x"}, {"WorkerIds", {"AGOOD"}}})
            .body["__type"] == "RequestError");

  CHECK(call(fake, "DeleteWorkerBlock", {{"WorkerId", "ABAD"}, {"Reason", "Appealed"}}).status ==
        200);
  CHECK(fake.blocks().empty());
  CHECK_NOTHROW(fake.accept(other, "ABAD"));
}

TEST_CASE("an expiration in the past closes the HIT at once", "[mturk][fake]") {
  FakeMturk fake;
  const std::string id = create_hit(fake, hit_request(3));
  const std::string working = fake.accept(id, "AW1");
  const double now =
      std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
  CHECK(call(fake, "UpdateExpirationForHIT", {{"HITId", id}, {"ExpireAt", now - 60}}).status ==
        200);
  CHECK(fake.hits().at(0).status == "Unassignable");  // AW1 still works on it
  CHECK_THROWS_AS(fake.accept(id, "AW2"), std::runtime_error);
  fake.submit(working);
  CHECK(fake.hits().at(0).status == "Reviewable");
  CHECK(call(fake, "ApproveAssignment", {{"AssignmentId", working}}).status == 200);
  CHECK(call(fake, "DeleteHIT", {{"HITId", id}}).status == 200);

  // Extended again, an expired HIT takes workers again.
  const std::string again = create_hit(fake);
  call(fake, "UpdateExpirationForHIT", {{"HITId", again}, {"ExpireAt", now - 1}});
  CHECK(fake.hits().at(1).status == "Reviewable");
  call(fake, "UpdateExpirationForHIT", {{"HITId", again}, {"ExpireAt", now + 600}});
  CHECK(fake.hits().at(1).status == "Assignable");
  CHECK(fake.hits().at(1).expires_at == Approx(now + 600));
}

TEST_CASE("fail_next is consumed in order by the matching calls", "[mturk][fake]") {
  FakeMturk fake;
  fake.fail_next("", 2, "ThrottlingException", 400);
  fake.fail_next("SendBonus", 1, "ServiceFault", 500, "Try later");
  Reply r = call(fake, "GetAccountBalance");
  CHECK(r.status == 400);
  CHECK(r.body == json{{"__type", "ThrottlingException"}, {"message", "Rate exceeded"}});
  CHECK(call(fake, "ListHITs").body["__type"] == "ThrottlingException");
  CHECK(call(fake, "GetAccountBalance").status == 200);
  r = call(fake, "SendBonus", json::object());
  CHECK(r.status == 500);
  CHECK(r.body["__type"] == "ServiceFault");
  CHECK(r.body["Message"] == "Try later");
  CHECK(call(fake, "SendBonus", json::object()).body["TurkErrorCode"] ==
        "AWS.MechanicalTurk.MissingParameters");
  // A refused signature consumes nothing.
  fake.fail_next("GetAccountBalance", 1, "ThrottlingException", 400);
  Signing bad;
  bad.credentials.secret_access_key = "wrong";
  CHECK(call(fake, "GetAccountBalance", json::object(), bad).body["__type"] ==
        "InvalidSignatureException");
  CHECK(call(fake, "GetAccountBalance").body["__type"] == "ThrottlingException");
  CHECK(fake.calls().at("GetAccountBalance") == 4);
  CHECK(fake.calls().at("SendBonus") == 2);
}

TEST_CASE("stall_next holds the connection, applied or not, until released or destroyed",
          "[mturk][fake]") {
  auto fake = std::make_unique<FakeMturk>();
  const std::string id = create_hit(*fake);
  const std::string a = fake->accept(id, "AW1");
  fake->submit(a);
  const json bonus = {{"WorkerId", "AW1"},
                      {"AssignmentId", a},
                      {"BonusAmount", "1.00"},
                      {"Reason", "r"},
                      {"UniqueRequestToken", "t1"}};

  fake->stall_next("SendBonus", false);
  {
    Connection c(fake->port());
    CHECK(c.send(api_request(fake->port(), "SendBonus", bonus), 300ms).error == "timeout");
    CHECK(fake->bonuses().empty());  // not applied
    fake->release_stalls();
    const Reply closed = c.read(2000ms);
    CHECK(closed.status == 0);
    CHECK(closed.error != "timeout");  // the connection was closed, without an answer
  }

  fake->stall_next("SendBonus", true);
  Connection held(fake->port());
  CHECK(held.send(api_request(fake->port(), "SendBonus", bonus), 300ms).error == "timeout");
  CHECK(fake->bonuses().size() == 1);  // applied, though the client never heard
  // The client retries with the same token: the double says it was done.
  const Reply retry = call(*fake, "SendBonus", bonus);
  CHECK(retry.status == 400);
  CHECK(contains(message_of(retry), "UniqueRequestToken"));
  CHECK(fake->bonuses().size() == 1);

  fake.reset();  // the held connection is closed, not left hanging
  const Reply closed = held.read(2000ms);
  CHECK(closed.status == 0);
  CHECK(closed.error != "timeout");
}

TEST_CASE("a stalled connection blocks nobody, and keep-alive serves many calls on one",
          "[mturk][fake]") {
  FakeMturk fake;
  fake.stall_next("", false);
  Connection stalled(fake.port());
  CHECK(stalled.send(api_request(fake.port(), "ListHITs", json::object()), 200ms).error ==
        "timeout");
  Connection c(fake.port());
  for (int i = 0; i < 5; ++i)
    CHECK(c.send(api_request(fake.port(), "GetAccountBalance", json::object())).status == 200);
  CHECK(fake.calls().at("GetAccountBalance") == 5);
}

TEST_CASE("the control routes under /_fake/", "[mturk][fake]") {
  FakeMturk fake;
  const std::string id = create_hit(fake);
  Reply r = control(fake, http::verb::post, "/_fake/accept", {{"HITId", id}, {"WorkerId", "AW1"}});
  REQUIRE(r.status == 200);
  const std::string a = r.body["AssignmentId"];
  r = control(fake, http::verb::post, "/_fake/accept", {{"HITId", "NOPE"}, {"WorkerId", "AW1"}});
  CHECK(r.status == 400);
  CHECK(contains(r.body["error"], "NOPE"));
  CHECK(control(fake, http::verb::post, "/_fake/submit", {{"AssignmentId", a}, {"Answer", "<A/>"}})
            .status == 200);
  CHECK(
      control(
          fake, http::verb::post, "/_fake/fail",
          {{"Operation", "GetHIT"}, {"Times", 1}, {"Type", "ThrottlingException"}, {"Status", 400}})
          .status == 200);
  CHECK(call(fake, "GetHIT", {{"HITId", id}}).body["__type"] == "ThrottlingException");
  CHECK(call(fake, "GetHIT", {{"HITId", id}}).status == 200);
  r = control(fake, http::verb::get, "/_fake/state");
  REQUIRE(r.status == 200);
  CHECK(r.body["HITs"].size() == 1);
  CHECK(r.body["Assignments"][0]["AssignmentStatus"] == "Submitted");
  CHECK(r.body["Assignments"][0]["Answer"] == "<A/>");
  CHECK(r.body["Balance"].get<double>() == Approx(10000 - 1.5 * 2 * 1.2));
  CHECK(r.body["Calls"]["GetHIT"] == 2);
  CHECK(r.body["Bonuses"].empty());
  CHECK(control(fake, http::verb::get, "/_fake/nothing").status == 404);
}

TEST_CASE("the binary prints its endpoint and stops on SIGTERM", "[mturk][fake]") {
  int out[2];
  REQUIRE(pipe(out) == 0);
  const pid_t pid = fork();
  REQUIRE(pid >= 0);
  if (pid == 0) {
    dup2(out[1], STDOUT_FILENO);
    close(out[0]);
    close(out[1]);
    execl(FAKE_MTURK_BIN, FAKE_MTURK_BIN, "--secret", "another/secret", nullptr);
    _exit(127);
  }
  close(out[1]);
  std::string line;
  char ch = 0;
  while (read(out[0], &ch, 1) == 1 && ch != '\n') line += ch;
  close(out[0]);
  const std::string prefix = "fake-mturk listening on http://127.0.0.1:";
  REQUIRE(line.rfind(prefix, 0) == 0);
  const int port = std::stoi(line.substr(prefix.size()));
  CHECK(port > 0);

  // Signed with the secret it was given.
  sigv4::Request r;
  r.method = "POST";
  r.path = "/";
  r.headers = {{"Host", "127.0.0.1:" + std::to_string(port)},
               {"Content-Type", "application/x-amz-json-1.1"},
               {"X-Amz-Target", "MTurkRequesterServiceV20170117.GetAccountBalance"}};
  r.body = "{}";
  sigv4::sign(r, {defaults.access_key_id, "another/secret", ""}, {"us-east-1", "mturk-requester"},
              sigv4::amz_time(std::chrono::system_clock::now()));
  http::request<http::string_body> req{http::verb::post, "/", 11};
  for (const auto& h : r.headers) req.set(h.name, h.value);
  req.body() = r.body;
  req.prepare_payload();
  {
    Connection c(static_cast<unsigned short>(port));
    CHECK(c.send(req).status == 200);
  }
  REQUIRE(kill(pid, SIGTERM) == 0);
  int status = 0;
  REQUIRE(waitpid(pid, &status, 0) == pid);
  CHECK(WIFEXITED(status));
  CHECK(WEXITSTATUS(status) == 0);
}
