// The requester client (client.hpp): the transport (Beast over Asio SSL, one
// connection per attempt), the retry loop, and the operations' JSON. All of
// Beast's SSL code of the program is in this file.
#include "server/mturk/client.hpp"

#include <openssl/evp.h>
#include <openssl/ssl.h>

#include <algorithm>
#include <boost/asio/ip/address.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/ssl.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/this_coro.hpp>
#include <boost/asio/use_awaitable.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/ssl.hpp>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <mutex>
#include <random>

#include "server/store/store.hpp"

namespace crowddrone::server::mturk {
namespace {

namespace beast = boost::beast;
namespace http = beast::http;
namespace ssl = net::ssl;
using tcp = net::ip::tcp;
using net::use_awaitable;
using json = nlohmann::json;

constexpr std::string_view target_prefix = "MTurkRequesterServiceV20170117.";
constexpr std::size_t max_answer_bytes = 16 << 20;

double unix_seconds() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

struct Answer {
  int status = 0;
  std::string body;
  std::string request_id;
};

// One request and its answer on an open stream.
template <class Stream>
net::awaitable<Answer> exchange(Stream& stream, http::request<http::string_body>& request) {
  co_await http::async_write(stream, request, use_awaitable);
  beast::flat_buffer buffer;
  http::response_parser<http::string_body> parser;
  parser.body_limit(max_answer_bytes);
  co_await http::async_read(stream, buffer, parser, use_awaitable);
  auto& res = parser.get();
  co_return Answer{static_cast<int>(res.result_int()), std::move(res.body()),
                   std::string(res["x-amzn-RequestId"])};
}

std::string host_header(const Endpoint& e) {
  const bool default_port = e.port == (e.tls ? "443" : "80");
  const std::string host = e.host.find(':') != std::string::npos ? "[" + e.host + "]" : e.host;
  return default_port ? host : host + ":" + e.port;
}

// The answer's error as the API states it (answer.hpp).
ApiError error_of(const std::string& operation, const Answer& a) {
  return answer_error(operation, a.status, a.body, a.request_id);
}

bool retryable(const ApiError& e, bool network_fatal) {
  if (e.http_status == 0) return !network_fatal;
  static constexpr std::string_view throttles[] = {"ThrottlingException",
                                                   "Throttling",
                                                   "ThrottledException",
                                                   "RequestLimitExceeded",
                                                   "TooManyRequestsException",
                                                   "ServiceFault",
                                                   "ServiceUnavailable",
                                                   "RequestThrottledException",
                                                   "ProvisionedThroughputExceededException"};
  return e.http_status >= 500 ||
         std::find(std::begin(throttles), std::end(throttles), e.type) != std::end(throttles);
}

json requirement_json(const QualificationRequirement& q) {
  json r = {{"QualificationTypeId", q.type_id}, {"Comparator", q.comparator}};
  if (!q.integers.empty()) r["IntegerValues"] = q.integers;
  if (!q.countries.empty()) {
    json locales = json::array();
    for (const auto& c : q.countries) locales.push_back({{"Country", c}});
    r["LocaleValues"] = locales;
  }
  if (!q.actions_guarded.empty()) r["ActionsGuarded"] = q.actions_guarded;
  return r;
}

}  // namespace

Endpoint parse_endpoint(std::string_view url) {
  Endpoint e;
  std::string_view rest;
  if (url.starts_with("https://")) {
    rest = url.substr(8);
  } else if (url.starts_with("http://")) {
    e.tls = false;
    rest = url.substr(7);
  } else {
    throw std::invalid_argument("the endpoint must be an https:// URL: " + std::string(url));
  }
  while (rest.ends_with('/')) rest.remove_suffix(1);
  if (rest.find_first_of("/?#@") != std::string_view::npos)
    throw std::invalid_argument("the endpoint must be a bare https://HOST[:PORT]: " +
                                std::string(url));
  std::string_view host = rest, port;
  if (rest.starts_with('[')) {
    const auto close = rest.find(']');
    if (close == std::string_view::npos)
      throw std::invalid_argument("bad endpoint host: " + std::string(url));
    host = rest.substr(1, close - 1);
    if (close + 1 < rest.size()) {
      if (rest[close + 1] != ':') throw std::invalid_argument("bad endpoint: " + std::string(url));
      port = rest.substr(close + 2);
    }
  } else if (const auto colon = rest.find(':'); colon != std::string_view::npos) {
    host = rest.substr(0, colon);
    port = rest.substr(colon + 1);
  }
  if (host.empty()) throw std::invalid_argument("the endpoint has no host: " + std::string(url));
  if (!port.empty() && (port.find_first_not_of("0123456789") != std::string_view::npos ||
                        port.size() > 5 || std::stoi(std::string(port)) > 65535))
    throw std::invalid_argument("bad endpoint port: " + std::string(url));
  e.host = host;
  e.port = port.empty() ? (e.tls ? "443" : "80") : std::string(port);
  e.url = (e.tls ? "https://" : "http://") + std::string(rest);
  if (!e.tls) {
    boost::system::error_code ec;
    const auto address = net::ip::make_address(e.host, ec);
    if (e.host != "localhost" && (ec || !address.is_loopback()))
      throw std::invalid_argument("plain http:// is only for a loopback address (a test double): " +
                                  std::string(url));
  }
  return e;
}

struct Client::Impl {
  net::any_io_executor executor;
  ClientConfig config;
  Store* store = nullptr;
  std::string host;  // the Host header
  std::optional<ssl::context> tls;
  std::mutex rng_mutex;
  std::mt19937_64 rng{std::random_device{}()};

  double backoff_s(int attempt) {
    const double ceiling =
        std::min(config.retry.cap_s, config.retry.base_s * std::pow(2.0, attempt - 1));
    std::lock_guard lock(rng_mutex);
    return std::uniform_real_distribution<double>(0.0, ceiling)(rng);  // full jitter
  }

  net::awaitable<Answer> post(const Request& signed_request) {
    const Endpoint& e = config.endpoint;
    auto ex = co_await net::this_coro::executor;
    tcp::resolver resolver(ex);
    const auto addresses = co_await resolver.async_resolve(e.host, e.port, use_awaitable);
    http::request<http::string_body> req{http::verb::post, signed_request.path, 11};
    for (const Header& h : signed_request.headers) req.insert(h.name, h.value);
    req.set(http::field::user_agent, "crowddrone/" CROWDDRONE_VERSION);  // after signing: unsigned
    req.body() = signed_request.body;
    req.prepare_payload();
    const auto timeout = std::chrono::duration_cast<std::chrono::steady_clock::duration>(
        std::chrono::duration<double>(config.timeout_s));
    if (!tls) {
      beast::tcp_stream stream(ex);
      stream.expires_after(timeout);
      co_await stream.async_connect(addresses, use_awaitable);
      Answer a = co_await exchange(stream, req);
      beast::error_code ignored;
      stream.socket().shutdown(tcp::socket::shutdown_both, ignored);
      co_return a;
    }
    beast::ssl_stream<beast::tcp_stream> stream(ex, *tls);
    if (SSL_set_tlsext_host_name(stream.native_handle(), e.host.c_str()) != 1)
      throw boost::system::system_error(
          boost::system::error_code(static_cast<int>(::ERR_get_error()),
                                    net::error::get_ssl_category()),
          "SNI");
    stream.set_verify_mode(ssl::verify_peer);
    stream.set_verify_callback(ssl::host_name_verification(e.host));
    beast::get_lowest_layer(stream).expires_after(timeout);
    co_await beast::get_lowest_layer(stream).async_connect(addresses, use_awaitable);
    co_await stream.async_handshake(ssl::stream_base::client, use_awaitable);
    Answer a = co_await exchange(stream, req);
    beast::get_lowest_layer(stream).close();  // no close_notify wait: the answer is complete
    co_return a;
  }

  void record(const CallRecord& r) const {
    if (store == nullptr) return;
    store->append(rows::MturkCall{r.at, config.endpoint.url, r.operation, r.request, r.status,
                                  r.error, r.message, r.response, r.attempts, r.duration_s});
  }
};

Client::Client(net::any_io_executor executor, ClientConfig config, Store* store)
    : impl_(std::make_shared<Impl>()) {
  impl_->executor = std::move(executor);
  impl_->config = std::move(config);
  impl_->store = store;
  impl_->host = host_header(impl_->config.endpoint);
  if (impl_->config.endpoint.tls) {
    ssl::context& ctx = impl_->tls.emplace(ssl::context::tls_client);
    ctx.set_options(ssl::context::default_workarounds | ssl::context::no_sslv2 |
                    ssl::context::no_sslv3 | ssl::context::no_tlsv1 | ssl::context::no_tlsv1_1);
    if (const char* bundle = std::getenv("AWS_CA_BUNDLE"); bundle != nullptr && *bundle != '\0') {
      boost::system::error_code ec;
      ctx.load_verify_file(bundle, ec);
      if (ec)
        throw std::runtime_error(std::string("cannot read the CA bundle in AWS_CA_BUNDLE (") +
                                 bundle + "): " + ec.message());
    } else {
      ctx.set_default_verify_paths();  // Debian: /etc/ssl/certs (ca-certificates)
    }
    ctx.set_verify_mode(ssl::verify_peer);
  }
}

Client::~Client() = default;

const Endpoint& Client::endpoint() const { return impl_->config.endpoint; }

net::awaitable<json> Client::call(std::string operation, json request) {
  if (!request.is_object())
    throw std::invalid_argument("MTurk " + operation + ": the request must be a JSON object");
  const std::shared_ptr<Impl> impl = impl_;  // alive for the whole call
  const Scope scope{"us-east-1", "mturk-requester"};
  CallRecord rec;
  rec.at = unix_seconds();
  rec.operation = operation;
  rec.request = request.dump();
  const auto started = std::chrono::steady_clock::now();
  const auto finish = [&] {
    rec.duration_s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
    impl->record(rec);
  };
  for (int attempt = 1;; ++attempt) {
    rec.attempts = attempt;
    Request req{"POST",
                "/",
                "",
                {{"Host", impl->host},
                 {"Content-Type", "application/x-amz-json-1.1"},
                 {"X-Amz-Target", std::string(target_prefix) + operation}},
                rec.request};
    sign(req, impl->config.credentials, scope, amz_time(std::chrono::system_clock::now()));
    std::optional<ApiError> error;
    bool fatal = false;
    try {
      Answer a = co_await impl->post(req);
      rec.status = a.status;
      if (a.status == 200) {
        try {
          json answer = answer_object(operation, a.body, a.request_id);
          rec.error.clear();
          rec.message.clear();
          rec.response = std::move(a.body);
          finish();
          co_return answer;
        } catch (const ApiError& e) {
          error.emplace(e);
        }
      } else {
        error.emplace(error_of(operation, a));
      }
    } catch (const boost::system::system_error& e) {
      rec.status = 0;
      // A certificate or TLS failure will not mend by itself; a refused or timed-out connection
      // may.
      fatal = e.code().category() == net::error::get_ssl_category();
      error.emplace(operation, 0, "network",
                    "cannot reach " + impl->config.endpoint.url + ": " + e.code().message(), "");
    }
    rec.error = error->type;
    rec.message = error->message;
    if (!retryable(*error, fatal) || attempt >= impl->config.retry.max_attempts) {
      finish();
      throw *error;
    }
    net::steady_timer timer(co_await net::this_coro::executor);
    timer.expires_after(std::chrono::duration_cast<std::chrono::steady_clock::duration>(
        std::chrono::duration<double>(impl->backoff_s(attempt))));
    co_await timer.async_wait(use_awaitable);
  }
}

std::string external_question(const std::string& url, int frame_height) {
  std::string escaped;
  for (const char c : url) {
    switch (c) {
      case '&': escaped += "&amp;"; break;
      case '<': escaped += "&lt;"; break;
      case '>': escaped += "&gt;"; break;
      case '"': escaped += "&quot;"; break;
      case '\'': escaped += "&apos;"; break;
      default: escaped += c;
    }
  }
  return "<ExternalQuestion xmlns=\"http://mechanicalturk.amazonaws.com/"
         "AWSMechanicalTurkDataSchemas/2006-07-14/ExternalQuestion.xsd\"><ExternalURL>" +
         escaped + "</ExternalURL><FrameHeight>" + std::to_string(frame_height) +
         "</FrameHeight></ExternalQuestion>";
}

net::awaitable<Hit> Client::create_hit(const HitSpec& spec) {
  json r = {{"MaxAssignments", spec.max_assignments},
            {"AutoApprovalDelayInSeconds", spec.auto_approve_s},
            {"LifetimeInSeconds", spec.lifetime_s},
            {"AssignmentDurationInSeconds", spec.duration_s},
            {"Reward", format_usd(spec.reward_usd)},
            {"Title", spec.title},
            {"Description", spec.description},
            {"Question", external_question(spec.url, spec.frame_height)}};
  if (!spec.keywords.empty()) r["Keywords"] = spec.keywords;
  if (!spec.qualifications.empty()) {
    r["QualificationRequirements"] = json::array();
    for (const auto& q : spec.qualifications)
      r["QualificationRequirements"].push_back(requirement_json(q));
  }
  if (!spec.unique_token.empty()) r["UniqueRequestToken"] = spec.unique_token;
  const json a = co_await call("CreateHIT", std::move(r));
  co_return hit_answer("CreateHIT", a);
}

net::awaitable<Hit> Client::get_hit(const std::string& hit) {
  json r = {{"HITId", hit}};
  const json a = co_await call("GetHIT", std::move(r));
  co_return hit_answer("GetHIT", a);
}

net::awaitable<std::vector<Hit>> Client::list_hits() {
  std::vector<Hit> hits;
  std::string next;
  do {
    json r = {{"MaxResults", 100}};
    if (!next.empty()) r["NextToken"] = next;
    const json a = co_await call("ListHITs", std::move(r));
    Page<Hit> page = hits_page(a);
    hits.insert(hits.end(), page.items.begin(), page.items.end());
    next = std::move(page.next_token);
  } while (!next.empty());
  co_return hits;
}

net::awaitable<void> Client::update_expiration(const std::string& hit, double at) {
  json r = {{"HITId", hit}, {"ExpireAt", at}};
  co_await call("UpdateExpirationForHIT", std::move(r));
}

net::awaitable<void> Client::delete_hit(const std::string& hit) {
  json r = {{"HITId", hit}};
  co_await call("DeleteHIT", std::move(r));
}

net::awaitable<std::vector<Assignment>> Client::list_assignments(const std::string& hit) {
  std::vector<Assignment> out;
  std::string next;
  do {
    json r = {{"HITId", hit},
              {"MaxResults", 100},
              {"AssignmentStatuses", {"Submitted", "Approved", "Rejected"}}};
    if (!next.empty()) r["NextToken"] = next;
    const json a = co_await call("ListAssignmentsForHIT", std::move(r));
    Page<Assignment> page = assignments_page(a);
    out.insert(out.end(), page.items.begin(), page.items.end());
    next = std::move(page.next_token);
  } while (!next.empty());
  co_return out;
}

net::awaitable<void> Client::approve(const std::string& assignment, const std::string& feedback) {
  json r = {{"AssignmentId", assignment}};
  if (!feedback.empty()) r["RequesterFeedback"] = feedback;
  co_await call("ApproveAssignment", std::move(r));
}

net::awaitable<void> Client::reject(const std::string& assignment, const std::string& feedback) {
  json r = {{"AssignmentId", assignment}, {"RequesterFeedback", feedback}};
  co_await call("RejectAssignment", std::move(r));
}

net::awaitable<void> Client::send_bonus(const std::string& worker, const std::string& assignment,
                                        double amount_usd, const std::string& reason,
                                        const std::string& unique_token) {
  json r = {{"WorkerId", worker},
            {"AssignmentId", assignment},
            {"BonusAmount", format_usd(amount_usd)},
            {"Reason", reason}};
  if (!unique_token.empty()) r["UniqueRequestToken"] = unique_token;
  co_await call("SendBonus", std::move(r));
}

net::awaitable<void> Client::block_worker(const std::string& worker, const std::string& reason) {
  json r = {{"WorkerId", worker}, {"Reason", reason}};
  co_await call("CreateWorkerBlock", std::move(r));
}

net::awaitable<std::vector<WorkerBlock>> Client::list_worker_blocks() {
  std::vector<WorkerBlock> out;
  std::string next;
  do {
    json r = {{"MaxResults", 100}};
    if (!next.empty()) r["NextToken"] = next;
    const json a = co_await call("ListWorkerBlocks", std::move(r));
    Page<WorkerBlock> page = worker_blocks_page(a);
    out.insert(out.end(), page.items.begin(), page.items.end());
    next = std::move(page.next_token);
  } while (!next.empty());
  co_return out;
}

net::awaitable<std::vector<NotifyFailure>> Client::notify_workers(
    const std::string& subject, const std::string& message,
    const std::vector<std::string>& workers) {
  std::vector<NotifyFailure> failures;
  for (std::size_t i = 0; i < workers.size(); i += 100) {
    const std::vector<std::string> batch(
        workers.begin() + static_cast<std::ptrdiff_t>(i),
        workers.begin() + static_cast<std::ptrdiff_t>(std::min(workers.size(), i + 100)));
    json r = {{"Subject", subject}, {"MessageText", message}, {"WorkerIds", batch}};
    const json a = co_await call("NotifyWorkers", std::move(r));
    const std::vector<NotifyFailure> batch_failures = notify_failures(a);
    failures.insert(failures.end(), batch_failures.begin(), batch_failures.end());
  }
  co_return failures;
}

net::awaitable<Balance> Client::account_balance() {
  const json a = co_await call("GetAccountBalance", json::object());
  co_return balance_answer(a);
}

net::awaitable<std::string> Client::qualification_type(const std::string& name,
                                                       const std::string& description) {
  json query = {{"MustBeRequestable", false},
                {"MustBeOwnedByCaller", true},
                {"Query", name},
                {"MaxResults", 100}};
  const json found = co_await call("ListQualificationTypes", std::move(query));
  const std::string id = qualification_type_named(found, name);
  if (!id.empty()) co_return id;
  json creation = {
      {"Name", name}, {"Description", description}, {"QualificationTypeStatus", "Active"}};
  const json made = co_await call("CreateQualificationType", std::move(creation));
  co_return created_qualification_type(made);
}

net::awaitable<void> Client::associate_qualification(const std::string& type,
                                                     const std::string& worker, int value) {
  json r = {{"QualificationTypeId", type},
            {"WorkerId", worker},
            {"IntegerValue", value},
            {"SendNotification", false}};
  co_await call("AssociateQualificationWithWorker", std::move(r));
}

std::string format_usd(double usd) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.2f", std::round(usd * 100.0) / 100.0);
  return buf;
}

std::string request_token(std::string_view kind, std::string_view key) {
  unsigned char digest[EVP_MAX_MD_SIZE];
  unsigned int length = 0;
  if (EVP_Digest(key.data(), key.size(), digest, &length, EVP_sha256(), nullptr) != 1)
    throw std::runtime_error("SHA-256 failed");
  static constexpr char hex[] = "0123456789abcdef";
  std::string token(kind.substr(0, 20));
  token += '-';
  for (unsigned int i = 0; i < 20; ++i) {  // 40 hex digits: <= 61 characters in all
    token += hex[digest[i] >> 4];
    token += hex[digest[i] & 15];
  }
  return token;
}

}  // namespace crowddrone::server::mturk
