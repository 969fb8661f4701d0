// The MTurk test double (fake_mturk.hpp): HTTP sessions as coroutines on one
// Asio thread, the SigV4 check of each request, the API's operations over the
// in-memory state, and the unsigned /_fake/ control routes. A request takes
// the state's mutex once, for as long as its operation runs; the public
// methods take it too, so a test may call them from any thread.
//
// Errors are what AWS sends: 400 or 500, `x-amzn-RequestId`, and a JSON body
// whose `__type` the SDKs map to the exception's name; MTurk's own
// (RequestError, ServiceFault) carry "Message" and "TurkErrorCode", and their
// message ends with the time in milliseconds, as MTurk's do; the credential
// and signature errors carry a lowercase "message". No message ever holds the
// secret or anything derived from it.
#include "tests/mturk/fake_mturk.hpp"

#include <openssl/crypto.h>

#include <algorithm>
#include <boost/asio/co_spawn.hpp>
#include <boost/asio/detached.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/redirect_error.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/use_awaitable.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <deque>
#include <initializer_list>
#include <mutex>
#include <optional>
#include <random>
#include <stdexcept>
#include <string_view>
#include <thread>
#include <utility>

#include "server/mturk/sigv4.hpp"

namespace fake_mturk {

namespace {

namespace net = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
using tcp = net::ip::tcp;
using json = nlohmann::json;
namespace sigv4 = crowddrone::server::mturk;
using HttpRequest = http::request<http::string_body>;
using HttpResponse = http::response<http::string_body>;

constexpr std::string_view target_prefix = "MTurkRequesterServiceV20170117.";
constexpr std::string_view json_type = "application/x-amz-json-1.1";
constexpr std::uint64_t max_body_bytes = 1 << 20;         // 1 MiB, then 413
constexpr auto idle_timeout = std::chrono::seconds(120);  // a kept-alive connection waits this long
constexpr auto write_timeout = std::chrono::seconds(30);
constexpr double skew_limit_s = 15 * 60;          // X-Amz-Date within 15 minutes of now, as AWS
constexpr double fee = 1.2;                       // MTurk's 20% commission on rewards and bonuses
constexpr int default_auto_approval_s = 2592000;  // 30 days, MTurk's default and maximum

std::string_view view(beast::string_view s) { return {s.data(), s.size()}; }

std::string lowercase(std::string_view s) {
  std::string out(s);
  for (char& c : out)
    if (c >= 'A' && c <= 'Z') c = static_cast<char>(c - 'A' + 'a');
  return out;
}

// One string from many pieces, without a temporary per '+'.
std::string concat(std::initializer_list<std::string_view> parts) {
  std::string out;
  for (const std::string_view p : parts) out += p;
  return out;
}

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.remove_suffix(1);
  return s;
}

// --- Time: epoch seconds, kept to the millisecond so they survive a round trip as Dates.

long long now_ms() {
  using namespace std::chrono;
  return duration_cast<milliseconds>(system_clock::now().time_since_epoch()).count();
}

std::chrono::system_clock::time_point time_point_of(double epoch_s) {
  using namespace std::chrono;
  return system_clock::time_point(duration_cast<system_clock::duration>(duration<double>(epoch_s)));
}

std::string amz_time_of(double epoch_s) { return sigv4::amz_time(time_point_of(epoch_s)); }

// "YYYYMMDDTHHMMSSZ" as epoch seconds; nullopt when malformed.
std::optional<double> parse_amz_time(std::string_view t) {
  using namespace std::chrono;
  if (t.size() != 16 || t[8] != 'T' || t[15] != 'Z') return std::nullopt;
  for (std::size_t i = 0; i < 15; ++i)
    if (i != 8 && (t[i] < '0' || t[i] > '9')) return std::nullopt;
  auto num = [&](std::size_t at, std::size_t n) {
    int v = 0;
    for (std::size_t i = at; i < at + n; ++i) v = v * 10 + (t[i] - '0');
    return v;
  };
  const year_month_day ymd{year{num(0, 4)}, month{static_cast<unsigned>(num(4, 2))},
                           day{static_cast<unsigned>(num(6, 2))}};
  const int h = num(9, 2), m = num(11, 2), s = num(13, 2);
  if (!ymd.ok() || h > 23 || m > 59 || s > 60) return std::nullopt;
  const auto tp = sys_days{ymd} + hours{h} + minutes{m} + seconds{s};
  return static_cast<double>(tp.time_since_epoch().count());
}

// RFC 7231's Date header, which the SDKs read to correct a skewed clock.
std::string http_date() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[64];
  std::strftime(buf, sizeof buf, "%a, %d %b %Y %H:%M:%S GMT", &tm);
  return buf;
}

// --- Money: amounts are strings of dollars with at most two decimals ("1.50").

std::optional<long long> parse_cents(std::string_view s) {
  const std::size_t dot = s.find('.');
  const std::string_view whole = s.substr(0, dot);
  const std::string_view frac = dot == std::string_view::npos ? "" : s.substr(dot + 1);
  if (whole.empty() || whole.size() > 9 || frac.size() > 2 ||
      (dot != std::string_view::npos && frac.empty()))
    return std::nullopt;
  long long cents = 0;
  for (const char c : whole) {
    if (c < '0' || c > '9') return std::nullopt;
    cents = cents * 10 + (c - '0');
  }
  cents *= 100;
  for (std::size_t i = 0; i < 2; ++i) {
    const char c = i < frac.size() ? frac[i] : '0';
    if (c < '0' || c > '9') return std::nullopt;
    cents += (i == 0 ? 10LL : 1LL) * (c - '0');
  }
  return cents;
}

std::string usd(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.2f", std::round(v * 100) / 100 + 0.0);
  return buf;
}

// --- Errors.

struct ApiError : std::runtime_error {
  ApiError(int status_, std::string type_, std::string message_, std::string turk_code_ = {})
      : std::runtime_error(message_),
        status(status_),
        type(std::move(type_)),
        message(std::move(message_)),
        turk_code(std::move(turk_code_)) {}
  int status;
  std::string type, message, turk_code;
};

// One of MTurk's own errors: a RequestError, its message stamped as MTurk stamps it.
ApiError request_error(std::string turk_code, const std::string& message) {
  return ApiError(400, "RequestError", message + " (" + std::to_string(now_ms()) + ")",
                  "AWS.MechanicalTurk." + std::move(turk_code));
}

ApiError invalid(const std::string& message) {
  return request_error("ParameterValidationError", message);
}

ApiError serialization(const std::string& message) {
  return ApiError(400, "SerializationException", message);
}

json error_body(const ApiError& e) {
  if (e.type == "RequestError" || e.type == "ServiceFault")
    return {{"__type", e.type}, {"Message", e.message}, {"TurkErrorCode", e.turk_code}};
  return {{"__type", e.type}, {"message", e.message}};
}

// --- The request's fields, typed as the API's model types them.

const json* field(const json& in, const char* name) {
  const auto it = in.find(name);
  return it == in.end() || it->is_null() ? nullptr : &*it;
}

[[noreturn]] void missing(const char* name) {
  throw request_error("MissingParameters",
                      std::string("The request is missing the required parameter ") + name + ".");
}

std::optional<std::string> opt_string(const json& in, const char* name) {
  const json* v = field(in, name);
  if (!v) return std::nullopt;
  if (!v->is_string()) throw serialization(std::string(name) + " must be a string");
  return v->get<std::string>();
}

std::string need_string(const json& in, const char* name) {
  auto v = opt_string(in, name);
  if (!v) missing(name);
  return *v;
}

std::optional<long long> opt_integer(const json& in, const char* name) {
  const json* v = field(in, name);
  if (!v) return std::nullopt;
  if (!v->is_number_integer()) throw serialization(std::string(name) + " must be an integer");
  return v->get<long long>();
}

long long need_integer(const json& in, const char* name) {
  auto v = opt_integer(in, name);
  if (!v) missing(name);
  return *v;
}

std::optional<bool> opt_bool(const json& in, const char* name) {
  const json* v = field(in, name);
  if (!v) return std::nullopt;
  if (!v->is_boolean()) throw serialization(std::string(name) + " must be a boolean");
  return v->get<bool>();
}

void check_range(const char* name, long long v, long long lo, long long hi) {
  if (v < lo || v > hi)
    throw invalid("Value " + std::to_string(v) + " for " + name + " is out of range: it must be " +
                  "between " + std::to_string(lo) + " and " + std::to_string(hi) + ".");
}

void check_length(const char* name, const std::string& s, std::size_t lo, std::size_t hi) {
  if (s.size() < lo || s.size() > hi)
    throw invalid(std::string(name) + " must be " + std::to_string(lo) + " to " +
                  std::to_string(hi) + " characters long (it is " + std::to_string(s.size()) +
                  ").");
}

// What is wrong with an ExternalQuestion, or "" when it is fine enough for
// MTurk: the URL (https, every '&' escaped) and the frame's height.
std::string external_question_problem(const std::string& q) {
  auto between = [&](std::string_view open, std::string_view close) -> std::optional<std::string> {
    const std::size_t a = q.find(open);
    if (a == std::string::npos) return std::nullopt;
    const std::size_t b = q.find(close, a + open.size());
    if (b == std::string::npos) return std::nullopt;
    return std::string(trim(std::string_view(q).substr(a + open.size(), b - a - open.size())));
  };
  if (q.find("<ExternalQuestion") == std::string::npos ||
      q.find("</ExternalQuestion>") == std::string::npos)
    return "the Question must be an <ExternalQuestion> (the test double supports no other kind)";
  const auto url = between("<ExternalURL>", "</ExternalURL>");
  if (!url) return "the ExternalQuestion has no <ExternalURL>...</ExternalURL>";
  if (url->rfind("https://", 0) != 0 || url->size() <= 8 || (*url)[8] == '/')
    return "the ExternalURL must be an https:// URL with a host";
  for (std::size_t i = url->find('&'); i != std::string::npos; i = url->find('&', i + 1)) {
    const std::size_t semi = url->find(';', i);
    const std::string entity = semi == std::string::npos ? "" : url->substr(i + 1, semi - i - 1);
    const bool ok = entity == "amp" || entity == "lt" || entity == "gt" || entity == "quot" ||
                    entity == "apos" || (entity.size() > 1 && entity[0] == '#');
    if (!ok) return "the ExternalURL has a bare '&' (XML needs it written as &amp;)";
  }
  const auto height = between("<FrameHeight>", "</FrameHeight>");
  if (!height) return "the ExternalQuestion has no <FrameHeight>N</FrameHeight>";
  if (height->empty() || height->size() > 6 ||
      !std::all_of(height->begin(), height->end(), [](char c) { return c >= '0' && c <= '9'; }))
    return "the FrameHeight must be a whole number of pixels";
  return "";
}

bool is_comparator(const std::string& c) {
  static const std::set<std::string> all = {"LessThan",    "LessThanOrEqualTo",
                                            "GreaterThan", "GreaterThanOrEqualTo",
                                            "EqualTo",     "NotEqualTo",
                                            "Exists",      "DoesNotExist",
                                            "In",          "NotIn"};
  return all.contains(c);
}

// The QualificationRequirements' shape, as MTurk checks it at CreateHIT.
void check_requirements(const json& list) {
  if (!list.is_array()) throw serialization("QualificationRequirements must be a list");
  for (const json& r : list) {
    if (!r.is_object()) throw serialization("a QualificationRequirement must be a structure");
    const std::string id = need_string(r, "QualificationTypeId");
    const std::string cmp = need_string(r, "Comparator");
    if (!is_comparator(cmp)) {
      constexpr std::string_view all =
          "LessThan, LessThanOrEqualTo, GreaterThan, GreaterThanOrEqualTo, EqualTo, NotEqualTo, "
          "Exists, DoesNotExist, In, NotIn";
      throw invalid(concat(
          {"Comparator '", cmp, "' of the requirement on ", id, " is not one of ", all, "."}));
    }
    std::size_t values = 0;
    if (const json* iv = field(r, "IntegerValues")) {
      if (!iv->is_array() ||
          !std::all_of(iv->begin(), iv->end(), [](const json& v) { return v.is_number_integer(); }))
        throw serialization("IntegerValues must be a list of integers");
      values += iv->size();
    }
    if (const json* lv = field(r, "LocaleValues")) {
      if (!lv->is_array()) throw serialization("LocaleValues must be a list");
      for (const json& l : *lv) {
        if (!l.is_object()) throw serialization("a Locale must be a structure");
        const std::string country = need_string(l, "Country");
        if (country.size() != 2)
          throw invalid("Locale Country must be an ISO 3166 two-letter code.");
      }
      values += lv->size();
    }
    const bool presence = cmp == "Exists" || cmp == "DoesNotExist";
    const bool set = cmp == "In" || cmp == "NotIn";
    if (presence && values != 0)
      throw invalid(
          concat({"The requirement on ", id, " with Comparator ", cmp, " takes no values."}));
    if (!presence && !set && values != 1)
      throw invalid(concat({"The requirement on ", id, " with Comparator ", cmp,
                            " takes exactly one IntegerValue or LocaleValue."}));
    if (set && values == 0)
      throw invalid(concat(
          {"The requirement on ", id, " with Comparator ", cmp, " takes one or more values."}));
    if (const auto guarded = opt_string(r, "ActionsGuarded")) {
      if (*guarded != "Accept" && *guarded != "PreviewAndAccept" &&
          *guarded != "DiscoverPreviewAndAccept")
        throw invalid(
            "ActionsGuarded must be Accept, PreviewAndAccept or DiscoverPreviewAndAccept.");
    }
    opt_bool(r, "RequiredToPreview");
  }
}

// --- The state.

struct Hit {
  HitInfo info;  // info.status is only "Disposed" or ""; the rest is computed
  std::string group_id, annotation;
  std::vector<std::size_t> assignments;  // indices into State::assignments
};

struct Assignment {
  AssignmentInfo info;
  double deadline = 0, auto_approval_at = 0, approved_at = 0, rejected_at = 0;
};

struct QualificationType {
  std::string id, name, description, keywords, status;
  bool auto_granted = false, requestable = false;
  std::optional<long long> auto_granted_value;
  double created_at = 0;
  std::map<std::string, long long> workers;  // worker -> IntegerValue
};

struct Fault {
  std::string operation;  // "" = any
  int times;
  std::string type;
  int status;
  std::string message;
};

struct Stall {
  std::string operation;  // "" = any
  bool apply;
};

struct Used {  // a UniqueRequestToken already processed
  std::string request_id, hit_id;
};

struct Cursor {  // what a NextToken stands for
  std::string operation, key;
  std::size_t offset;
};

struct Call {
  double now;
  std::string request_id;
};

struct Counts {
  int pending = 0, submitted = 0, reviewed = 0;  // Accepted / Submitted / Approved+Rejected
};

// Everything the double keeps. Not locked itself: Impl holds the mutex
// around every use.
class State {
 public:
  explicit State(const Options& options)
      : balance_(options.balance_usd), rng_(std::random_device{}()) {}

  // The operation's response; throws ApiError (UnknownOperationException when
  // the double does not know it).
  json call(const std::string& operation, const json& in, const Call& c);

  std::string accept(const std::string& hit, const std::string& worker, double now);
  void submit(const std::string& assignment, const std::string& answer, double now);

  std::string random_id(std::size_t n) {
    static constexpr char alphabet[] = "0123456789ABCDEFGHIJKLMNOPQRSTUVWXYZ";
    std::uniform_int_distribution<int> pick(0, 35);
    std::string s(n, '0');
    for (char& ch : s) ch = alphabet[pick(rng_)];
    return s;
  }

  std::string request_id() {
    static constexpr char digits[] = "0123456789abcdef";
    std::uniform_int_distribution<int> pick(0, 15);
    std::string s = "xxxxxxxx-xxxx-4xxx-yxxx-xxxxxxxxxxxx";
    for (char& ch : s) {
      if (ch == 'x') ch = digits[pick(rng_)];
      if (ch == 'y') ch = digits[8 + pick(rng_) % 4];
    }
    return s;
  }

  // Abandons assignments past their Deadline and approves those past their
  // AutoApprovalTime, as MTurk does by itself.
  void settle(double now);
  std::string status_of(const Hit& h, double now) const;
  HitInfo info_of(const Hit& h, double now) const {
    HitInfo i = h.info;
    i.status = status_of(h, now);
    return i;
  }
  json hit_json(const Hit& h, double now) const;
  static json assignment_json(const Assignment& a);
  json state_json(double now) const;

  std::vector<Hit> hits;
  std::map<std::string, std::size_t> hit_index;
  std::vector<Assignment> assignments;
  std::map<std::string, std::size_t> assignment_index;
  std::vector<Bonus> bonuses;
  std::vector<Block> blocks;
  std::vector<Notification> notifications;
  std::vector<QualificationType> qualification_types;
  std::map<std::string, int> calls;
  int refused = 0;
  std::deque<Fault> faults;
  std::deque<Stall> stalls;
  double balance() const { return balance_; }

 private:
  using Operation = json (State::*)(const json&, const Call&);
  static const std::map<std::string, Operation, std::less<>>& operations();

  Hit& find_hit(const std::string& id);
  Assignment& find_assignment(const std::string& id);
  QualificationType* find_type(const std::string& id);
  Counts counts(const Hit& h) const;
  bool blocked(const std::string& worker) const;
  void spend(double usd);
  // [begin, end) of one page of `total` items; sets NextToken and NumResults.
  std::pair<std::size_t, std::size_t> page(const json& in, const std::string& operation,
                                           const std::string& key, std::size_t total, json& out);

  json create_hit(const json& in, const Call& c);
  json get_hit(const json& in, const Call& c);
  json list_hits(const json& in, const Call& c);
  json update_expiration(const json& in, const Call& c);
  json delete_hit(const json& in, const Call& c);
  json list_assignments(const json& in, const Call& c);
  json get_assignment(const json& in, const Call& c);
  json approve(const json& in, const Call& c);
  json reject(const json& in, const Call& c);
  json send_bonus(const json& in, const Call& c);
  json list_bonuses(const json& in, const Call& c);
  json create_block(const json& in, const Call& c);
  json list_blocks(const json& in, const Call& c);
  json delete_block(const json& in, const Call& c);
  json notify(const json& in, const Call& c);
  json balance_of(const json& in, const Call& c);
  json create_type(const json& in, const Call& c);
  json list_types(const json& in, const Call& c);
  json associate(const json& in, const Call& c);

  double balance_;
  std::mt19937_64 rng_;
  std::map<std::string, std::pair<std::string, std::string>> hit_types_;  // key -> (type, group)
  std::map<std::string, Used> hit_tokens_, bonus_tokens_;
  std::map<std::string, Cursor> cursors_;
};

const std::map<std::string, State::Operation, std::less<>>& State::operations() {
  static const std::map<std::string, Operation, std::less<>> table = {
      {"CreateHIT", &State::create_hit},
      {"GetHIT", &State::get_hit},
      {"ListHITs", &State::list_hits},
      {"UpdateExpirationForHIT", &State::update_expiration},
      {"DeleteHIT", &State::delete_hit},
      {"ListAssignmentsForHIT", &State::list_assignments},
      {"GetAssignment", &State::get_assignment},
      {"ApproveAssignment", &State::approve},
      {"RejectAssignment", &State::reject},
      {"SendBonus", &State::send_bonus},
      {"ListBonusPayments", &State::list_bonuses},
      {"CreateWorkerBlock", &State::create_block},
      {"ListWorkerBlocks", &State::list_blocks},
      {"DeleteWorkerBlock", &State::delete_block},
      {"NotifyWorkers", &State::notify},
      {"GetAccountBalance", &State::balance_of},
      {"CreateQualificationType", &State::create_type},
      {"ListQualificationTypes", &State::list_types},
      {"AssociateQualificationWithWorker", &State::associate},
  };
  return table;
}

json State::call(const std::string& operation, const json& in, const Call& c) {
  const auto it = operations().find(operation);
  if (it == operations().end())
    throw ApiError(400, "UnknownOperationException",
                   "The test double does not implement the operation '" + operation + "'.");
  settle(c.now);
  return (this->*(it->second))(in, c);
}

void State::settle(double now) {
  for (Assignment& a : assignments) {
    if (a.info.status == "Accepted" && now >= a.deadline) a.info.status = "Abandoned";
    if (a.info.status == "Submitted" && now >= a.auto_approval_at) {
      a.info.status = "Approved";
      a.approved_at = a.auto_approval_at;
    }
  }
}

Counts State::counts(const Hit& h) const {
  Counts n;
  for (const std::size_t i : h.assignments) {
    const std::string& s = assignments[i].info.status;
    if (s == "Accepted") ++n.pending;
    if (s == "Submitted") ++n.submitted;
    if (s == "Approved" || s == "Rejected") ++n.reviewed;
  }
  return n;
}

std::string State::status_of(const Hit& h, double now) const {
  if (h.info.status == "Disposed") return "Disposed";
  const Counts n = counts(h);
  const bool expired = now >= h.info.expires_at;
  const int available = h.info.max_assignments - n.pending - n.submitted - n.reviewed;
  if (!expired && available > 0) return "Assignable";
  return n.pending > 0 ? "Unassignable" : "Reviewable";
}

json State::hit_json(const Hit& h, double now) const {
  const Counts n = counts(h);
  const std::string status = status_of(h, now);
  const bool open = status == "Assignable";
  json j = {{"HITId", h.info.id},
            {"HITTypeId", h.info.type_id},
            {"HITGroupId", h.group_id},
            {"CreationTime", h.info.created_at},
            {"Title", h.info.title},
            {"Description", h.info.description},
            {"Question", h.info.question},
            {"HITStatus", status},
            {"MaxAssignments", h.info.max_assignments},
            {"Reward", h.info.reward},
            {"AutoApprovalDelayInSeconds", h.info.auto_approval_s},
            {"Expiration", h.info.expires_at},
            {"AssignmentDurationInSeconds", h.info.duration_s},
            {"QualificationRequirements", h.info.qualification_requirements.is_null()
                                              ? json::array()
                                              : h.info.qualification_requirements},
            {"HITReviewStatus", "NotReviewed"},
            {"NumberOfAssignmentsPending", n.pending},
            {"NumberOfAssignmentsAvailable",
             open ? h.info.max_assignments - n.pending - n.submitted - n.reviewed : 0},
            {"NumberOfAssignmentsCompleted", n.reviewed}};
  if (!h.info.keywords.empty()) j["Keywords"] = h.info.keywords;
  if (!h.annotation.empty()) j["RequesterAnnotation"] = h.annotation;
  return j;
}

json State::assignment_json(const Assignment& a) {
  json j = {{"AssignmentId", a.info.id},
            {"WorkerId", a.info.worker},
            {"HITId", a.info.hit},
            {"AssignmentStatus", a.info.status},
            {"AcceptTime", a.info.accepted_at},
            {"Deadline", a.deadline}};
  if (a.info.submitted_at > 0) {
    j["SubmitTime"] = a.info.submitted_at;
    j["AutoApprovalTime"] = a.auto_approval_at;
    j["Answer"] = a.info.answer;
  }
  if (a.approved_at > 0) j["ApprovalTime"] = a.approved_at;
  if (a.rejected_at > 0) j["RejectionTime"] = a.rejected_at;
  if (!a.info.feedback.empty()) j["RequesterFeedback"] = a.info.feedback;
  return j;
}

Hit& State::find_hit(const std::string& id) {
  const auto it = hit_index.find(id);
  if (it == hit_index.end())
    throw request_error("HITDoesNotExist", "Hit " + id + " does not exist.");
  return hits[it->second];
}

Assignment& State::find_assignment(const std::string& id) {
  const auto it = assignment_index.find(id);
  // One still being worked on is not the requester's to see yet.
  if (it == assignment_index.end() || assignments[it->second].info.status == "Accepted" ||
      assignments[it->second].info.status == "Abandoned")
    throw request_error("AssignmentDoesNotExist", "Assignment " + id + " does not exist.");
  return assignments[it->second];
}

QualificationType* State::find_type(const std::string& id) {
  for (QualificationType& q : qualification_types)
    if (q.id == id) return &q;
  return nullptr;
}

bool State::blocked(const std::string& worker) const {
  return std::any_of(blocks.begin(), blocks.end(),
                     [&](const Block& b) { return b.worker == worker; });
}

void State::spend(double amount) {
  if (amount > balance_ + 1e-9)
    throw request_error("InsufficientFunds",
                        "Insufficient funds: this costs $" + usd(amount) +
                            " (with MTurk's fee) and the available balance is $" + usd(balance_) +
                            ".");
  balance_ -= amount;
}

std::pair<std::size_t, std::size_t> State::page(const json& in, const std::string& operation,
                                                const std::string& key, std::size_t total,
                                                json& out) {
  const long long max = opt_integer(in, "MaxResults").value_or(10);
  check_range("MaxResults", max, 1, 100);
  std::size_t begin = 0;
  if (const auto token = opt_string(in, "NextToken")) {
    const auto it = cursors_.find(*token);
    if (it == cursors_.end() || it->second.operation != operation || it->second.key != key)
      throw invalid("The NextToken is not valid for this " + operation + " request.");
    begin = std::min(it->second.offset, total);
  }
  const std::size_t end = std::min(total, begin + static_cast<std::size_t>(max));
  if (end < total) {
    const std::string token = random_id(40);
    cursors_[token] = {operation, key, end};
    out["NextToken"] = token;
  }
  out["NumResults"] = end - begin;
  return {begin, end};
}

std::string State::accept(const std::string& hit_id, const std::string& worker, double now) {
  settle(now);
  const auto hit_it = hit_index.find(hit_id);
  if (hit_it == hit_index.end()) throw std::runtime_error("accept: no HIT " + hit_id);
  Hit& h = hits[hit_it->second];
  const std::string status = status_of(h, now);
  if (status != "Assignable")
    throw std::runtime_error("accept: HIT " + hit_id + " is " + status + ", not Assignable");
  if (worker.empty()) throw std::runtime_error("accept: an empty WorkerId");
  if (blocked(worker)) throw std::runtime_error("accept: worker " + worker + " is blocked");
  for (const std::size_t i : h.assignments)
    if (assignments[i].info.worker == worker && assignments[i].info.status != "Abandoned")
      throw std::runtime_error(
          concat({"accept: worker ", worker, " already has an assignment of ", hit_id}));
  if (h.info.qualification_requirements.is_array()) {
    for (const json& r : h.info.qualification_requirements) {
      const std::string type_id = r.value("QualificationTypeId", "");
      const std::string cmp = r.value("Comparator", "");
      const QualificationType* q = find_type(type_id);
      if (!q) continue;  // MTurk's system qualifications (approval rate, locale, ...) pass
      const auto has = q->workers.find(worker);
      bool ok = false;
      if (cmp == "DoesNotExist") {
        ok = has == q->workers.end();
      } else if (cmp == "Exists") {
        ok = has != q->workers.end();
      } else if (has != q->workers.end()) {
        const long long v = has->second;
        std::vector<long long> values;
        for (const json& x : r.value("IntegerValues", json::array()))
          values.push_back(x.get<long long>());
        const long long first = values.empty() ? 0 : values.front();
        const bool in_set = std::find(values.begin(), values.end(), v) != values.end();
        ok = (cmp == "LessThan" && v < first) || (cmp == "LessThanOrEqualTo" && v <= first) ||
             (cmp == "GreaterThan" && v > first) || (cmp == "GreaterThanOrEqualTo" && v >= first) ||
             (cmp == "EqualTo" && v == first) || (cmp == "NotEqualTo" && v != first) ||
             (cmp == "In" && in_set) || (cmp == "NotIn" && !in_set);
      }
      if (!ok)
        throw std::runtime_error(
            concat({"accept: worker ", worker, " does not meet the requirement ", cmp,
                    " on qualification ", type_id}));
    }
  }
  Assignment a;
  a.info.id = random_id(30);
  a.info.hit = hit_id;
  a.info.worker = worker;
  a.info.status = "Accepted";
  a.info.accepted_at = now;
  a.deadline = now + h.info.duration_s;
  assignment_index[a.info.id] = assignments.size();
  h.assignments.push_back(assignments.size());
  assignments.push_back(std::move(a));
  return assignments.back().info.id;
}

void State::submit(const std::string& id, const std::string& answer, double now) {
  settle(now);
  const auto it = assignment_index.find(id);
  if (it == assignment_index.end()) throw std::runtime_error("submit: no assignment " + id);
  Assignment& a = assignments[it->second];
  if (a.info.status != "Accepted")
    throw std::runtime_error("submit: assignment " + id + " is " + a.info.status +
                             ", not Accepted");
  a.info.status = "Submitted";
  a.info.submitted_at = now;
  a.info.answer = answer;
  a.auto_approval_at = now + hits[hit_index.at(a.info.hit)].info.auto_approval_s;
}

json State::create_hit(const json& in, const Call& c) {
  const long long lifetime = need_integer(in, "LifetimeInSeconds");
  const long long duration = need_integer(in, "AssignmentDurationInSeconds");
  const std::string reward = need_string(in, "Reward");
  const std::string title = need_string(in, "Title");
  const std::string description = need_string(in, "Description");
  const long long max = opt_integer(in, "MaxAssignments").value_or(1);
  const long long auto_approval =
      opt_integer(in, "AutoApprovalDelayInSeconds").value_or(default_auto_approval_s);
  const std::string keywords = opt_string(in, "Keywords").value_or("");
  const std::string annotation = opt_string(in, "RequesterAnnotation").value_or("");
  const auto token = opt_string(in, "UniqueRequestToken");
  if (field(in, "HITLayoutId") || field(in, "HITLayoutParameters"))
    throw invalid(
        "The test double supports only a Question (ExternalQuestion), not a HITLayoutId.");
  const std::string question = need_string(in, "Question");
  check_range("LifetimeInSeconds", lifetime, 30, 31536000);
  check_range("AssignmentDurationInSeconds", duration, 30, 31536000);
  check_range("MaxAssignments", max, 1, 1000000);
  check_range("AutoApprovalDelayInSeconds", auto_approval, 0, default_auto_approval_s);
  check_length("Title", title, 1, 128);
  check_length("Description", description, 1, 2000);
  check_length("Keywords", keywords, 0, 1000);
  check_length("Question", question, 1, 131072);
  const auto cents = parse_cents(reward);
  if (!cents) throw invalid("Reward '" + reward + "' must be an amount in USD, e.g. \"1.50\".");
  if (const std::string problem = external_question_problem(question); !problem.empty())
    throw invalid("The Question is not a valid ExternalQuestion: " + problem + ".");
  json requirements;
  if (const json* r = field(in, "QualificationRequirements")) {
    check_requirements(*r);
    requirements = *r;
  }
  if (token) {
    check_length("UniqueRequestToken", *token, 1, 64);
    if (const auto used = hit_tokens_.find(*token); used != hit_tokens_.end())
      throw request_error("DuplicateRequest",
                          "The HIT with ID \"" + used->second.hit_id + "\" already exists: the " +
                              "UniqueRequestToken \"" + *token + "\" was already used by request " +
                              used->second.request_id + ".");
  }
  spend(static_cast<double>(*cents) / 100 * static_cast<double>(max) * fee);

  // HITs with the same properties share a HIT type, as on MTurk.
  const std::string type_key =
      json{title, description, reward, duration, auto_approval, keywords, requirements}.dump();
  auto [type, fresh] = hit_types_.try_emplace(type_key);
  if (fresh) type->second = {random_id(30), random_id(30)};

  Hit h;
  h.info.id = random_id(30);
  h.info.type_id = type->second.first;
  h.group_id = type->second.second;
  h.info.title = title;
  h.info.description = description;
  h.info.keywords = keywords;
  h.info.question = question;
  h.info.reward = reward;
  h.info.max_assignments = static_cast<int>(max);
  h.info.duration_s = static_cast<int>(duration);
  h.info.auto_approval_s = static_cast<int>(auto_approval);
  h.info.created_at = c.now;
  h.info.expires_at = c.now + static_cast<double>(lifetime);
  h.info.qualification_requirements = requirements;
  h.info.unique_request_token = token.value_or("");
  h.annotation = annotation;
  if (token) hit_tokens_[*token] = {c.request_id, h.info.id};
  hit_index[h.info.id] = hits.size();
  hits.push_back(std::move(h));
  return {{"HIT", hit_json(hits.back(), c.now)}};
}

json State::get_hit(const json& in, const Call& c) {
  return {{"HIT", hit_json(find_hit(need_string(in, "HITId")), c.now)}};
}

json State::list_hits(const json& in, const Call& c) {
  std::vector<const Hit*> live;
  for (const Hit& h : hits)
    if (h.info.status != "Disposed") live.push_back(&h);
  json out = json::object();
  const auto [begin, end] = page(in, "ListHITs", "", live.size(), out);
  out["HITs"] = json::array();
  for (std::size_t i = begin; i < end; ++i) out["HITs"].push_back(hit_json(*live[i], c.now));
  return out;
}

json State::update_expiration(const json& in, const Call& c) {
  Hit& h = find_hit(need_string(in, "HITId"));
  const json* at = field(in, "ExpireAt");
  if (!at) missing("ExpireAt");
  if (!at->is_number()) throw serialization("ExpireAt must be a timestamp (epoch seconds)");
  if (h.info.status == "Disposed")
    throw request_error("InvalidHITState", "Hit " + h.info.id + " has been deleted.");
  // A time in the past expires the HIT at once.
  h.info.expires_at = std::max(at->get<double>(), c.now);
  return json::object();
}

json State::delete_hit(const json& in, const Call& c) {
  Hit& h = find_hit(need_string(in, "HITId"));
  const std::string status = status_of(h, c.now);
  if (status != "Reviewable")
    throw request_error("InvalidHITState",
                        "This HIT is currently in the state '" + status +
                            "'.  This operation can be called with a status of: Reviewing, "
                            "Reviewable");
  if (const Counts n = counts(h); n.submitted > 0)
    throw request_error("InvalidHITState",
                        "This HIT has " + std::to_string(n.submitted) +
                            " submitted assignment(s) neither approved nor rejected: review them " +
                            "before deleting the HIT.");
  h.info.status = "Disposed";
  return json::object();
}

json State::list_assignments(const json& in, const Call& /*c*/) {
  const std::string hit_id = need_string(in, "HITId");
  const Hit& h = find_hit(hit_id);
  std::set<std::string> wanted = {"Submitted", "Approved", "Rejected"};
  if (const json* s = field(in, "AssignmentStatuses")) {
    if (!s->is_array()) throw serialization("AssignmentStatuses must be a list");
    wanted.clear();
    for (const json& v : *s) {
      if (!v.is_string()) throw serialization("AssignmentStatuses must be a list of strings");
      const std::string status = v.get<std::string>();
      if (status != "Submitted" && status != "Approved" && status != "Rejected")
        throw invalid("AssignmentStatus '" + status +
                      "' is not one of Submitted, Approved, Rejected.");
      wanted.insert(status);
    }
  }
  std::vector<const Assignment*> listed;
  for (const std::size_t i : h.assignments)
    if (wanted.contains(assignments[i].info.status)) listed.push_back(&assignments[i]);
  json out = json::object();
  const auto [begin, end] =
      page(in, "ListAssignmentsForHIT", hit_id + json(wanted).dump(), listed.size(), out);
  out["Assignments"] = json::array();
  for (std::size_t i = begin; i < end; ++i)
    out["Assignments"].push_back(assignment_json(*listed[i]));
  return out;
}

json State::get_assignment(const json& in, const Call& c) {
  const Assignment& a = find_assignment(need_string(in, "AssignmentId"));
  return {{"Assignment", assignment_json(a)}, {"HIT", hit_json(find_hit(a.info.hit), c.now)}};
}

json State::approve(const json& in, const Call& c) {
  Assignment& a = find_assignment(need_string(in, "AssignmentId"));
  const std::string feedback = opt_string(in, "RequesterFeedback").value_or("");
  const bool override_rejection = opt_bool(in, "OverrideRejection").value_or(false);
  check_length("RequesterFeedback", feedback, 0, 1024);
  const bool ok =
      a.info.status == "Submitted" || (a.info.status == "Rejected" && override_rejection);
  if (!ok)
    throw request_error("InvalidAssignmentState",
                        "This operation can be called with a status of: Submitted (assignment " +
                            a.info.id + " is " + a.info.status + ")");
  a.info.status = "Approved";
  a.approved_at = c.now;
  a.rejected_at = 0;
  if (!feedback.empty()) a.info.feedback = feedback;
  return json::object();
}

json State::reject(const json& in, const Call& c) {
  Assignment& a = find_assignment(need_string(in, "AssignmentId"));
  const std::string feedback = need_string(in, "RequesterFeedback");
  check_length("RequesterFeedback", feedback, 1, 1024);
  if (a.info.status != "Submitted")
    throw request_error("InvalidAssignmentState",
                        "This operation can be called with a status of: Submitted (assignment " +
                            a.info.id + " is " + a.info.status + ")");
  a.info.status = "Rejected";
  a.rejected_at = c.now;
  a.info.feedback = feedback;
  return json::object();
}

json State::send_bonus(const json& in, const Call& c) {
  const std::string worker = need_string(in, "WorkerId");
  const std::string amount = need_string(in, "BonusAmount");
  const std::string assignment_id = need_string(in, "AssignmentId");
  const std::string reason = need_string(in, "Reason");
  const auto token = opt_string(in, "UniqueRequestToken");
  if (token) {
    check_length("UniqueRequestToken", *token, 1, 64);
    if (const auto used = bonus_tokens_.find(*token); used != bonus_tokens_.end())
      throw request_error("DuplicateRequest", "The UniqueRequestToken \"" + *token +
                                                  "\" has already been processed, by request " +
                                                  used->second.request_id +
                                                  ": no second bonus was sent.");
  }
  check_length("Reason", reason, 1, 4096);
  const auto cents = parse_cents(amount);
  if (!cents || *cents <= 0)
    throw invalid("BonusAmount '" + amount + "' must be a positive amount in USD, e.g. \"0.50\".");
  const Assignment& a = find_assignment(assignment_id);
  if (a.info.worker != worker)
    throw invalid("Assignment " + assignment_id + " was not done by worker " + worker + ".");
  if (a.info.status != "Submitted" && a.info.status != "Approved")
    throw request_error("InvalidAssignmentState",
                        "A bonus can be sent for an assignment with a status of: Submitted, "
                        "Approved (assignment " +
                            assignment_id + " is " + a.info.status + ")");
  spend(static_cast<double>(*cents) / 100 * fee);
  bonuses.push_back({worker, assignment_id, amount, reason, token.value_or(""), c.now});
  if (token) bonus_tokens_[*token] = {c.request_id, ""};
  return json::object();
}

json State::list_bonuses(const json& in, const Call& /*c*/) {
  const auto hit_id = opt_string(in, "HITId");
  const auto assignment_id = opt_string(in, "AssignmentId");
  if (hit_id.has_value() == assignment_id.has_value())
    throw invalid("ListBonusPayments takes either a HITId or an AssignmentId (one of them).");
  std::string key;
  std::vector<const Bonus*> listed;
  if (hit_id) {
    find_hit(*hit_id);
    key = "hit:" + *hit_id;
    for (const Bonus& b : bonuses)
      if (assignments[assignment_index.at(b.assignment)].info.hit == *hit_id) listed.push_back(&b);
  } else {
    find_assignment(*assignment_id);
    key = "assignment:" + *assignment_id;
    for (const Bonus& b : bonuses)
      if (b.assignment == *assignment_id) listed.push_back(&b);
  }
  json out = json::object();
  const auto [begin, end] = page(in, "ListBonusPayments", key, listed.size(), out);
  out["BonusPayments"] = json::array();
  for (std::size_t i = begin; i < end; ++i)
    out["BonusPayments"].push_back({{"WorkerId", listed[i]->worker},
                                    {"BonusAmount", listed[i]->amount},
                                    {"AssignmentId", listed[i]->assignment},
                                    {"Reason", listed[i]->reason},
                                    {"GrantTime", listed[i]->at}});
  return out;
}

json State::create_block(const json& in, const Call& /*c*/) {
  const std::string worker = need_string(in, "WorkerId");
  const std::string reason = need_string(in, "Reason");
  check_length("WorkerId", worker, 1, 64);
  check_length("Reason", reason, 1, 4096);
  for (Block& b : blocks)
    if (b.worker == worker) {
      b.reason = reason;
      return json::object();
    }
  blocks.push_back({worker, reason});
  return json::object();
}

json State::list_blocks(const json& in, const Call& /*c*/) {
  json out = json::object();
  const auto [begin, end] = page(in, "ListWorkerBlocks", "", blocks.size(), out);
  out["WorkerBlocks"] = json::array();
  for (std::size_t i = begin; i < end; ++i)
    out["WorkerBlocks"].push_back({{"WorkerId", blocks[i].worker}, {"Reason", blocks[i].reason}});
  return out;
}

json State::delete_block(const json& in, const Call& /*c*/) {
  const std::string worker = need_string(in, "WorkerId");
  opt_string(in, "Reason");
  std::erase_if(blocks, [&](const Block& b) { return b.worker == worker; });
  return json::object();
}

json State::notify(const json& in, const Call& /*c*/) {
  const std::string subject = need_string(in, "Subject");
  const std::string text = need_string(in, "MessageText");
  const json* ids = field(in, "WorkerIds");
  if (!ids) missing("WorkerIds");
  if (!ids->is_array() ||
      !std::all_of(ids->begin(), ids->end(), [](const json& v) { return v.is_string(); }))
    throw serialization("WorkerIds must be a list of strings");
  check_length("Subject", subject, 1, 200);
  check_length("MessageText", text, 1, 4096);
  if (ids->empty() || ids->size() > 100)
    throw invalid("WorkerIds must name 1 to 100 workers (it names " + std::to_string(ids->size()) +
                  ").");
  std::set<std::string> known;  // MTurk notifies only workers who have worked for the requester
  for (const Assignment& a : assignments) known.insert(a.info.worker);
  Notification n{subject, text, {}};
  json failures = json::array();
  for (const json& v : *ids) {
    const std::string worker = v.get<std::string>();
    std::string why;
    if (blocked(worker))
      why = "Worker " + worker + " is blocked by this requester.";
    else if (!known.contains(worker))
      why = "Worker " + worker + " has not worked for this requester.";
    if (why.empty())
      n.workers.push_back(worker);
    else
      failures.push_back({{"NotifyWorkersFailureCode", "HardFailure"},
                          {"NotifyWorkersFailureMessage", why},
                          {"WorkerId", worker}});
  }
  notifications.push_back(std::move(n));
  return {{"NotifyWorkersFailureStatuses", failures}};
}

json State::balance_of(const json& /*in*/, const Call& /*c*/) {
  return {{"AvailableBalance", usd(balance_)}, {"OnHoldBalance", "0.00"}};
}

json qualification_type_json(const QualificationType& q) {
  json j = {{"QualificationTypeId", q.id},
            {"CreationTime", q.created_at},
            {"Name", q.name},
            {"Description", q.description},
            {"QualificationTypeStatus", q.status},
            {"IsRequestable", q.requestable},
            {"AutoGranted", q.auto_granted}};
  if (!q.keywords.empty()) j["Keywords"] = q.keywords;
  if (q.auto_granted_value) j["AutoGrantedValue"] = *q.auto_granted_value;
  return j;
}

json State::create_type(const json& in, const Call& c) {
  QualificationType q;
  q.name = need_string(in, "Name");
  q.description = need_string(in, "Description");
  q.status = need_string(in, "QualificationTypeStatus");
  q.keywords = opt_string(in, "Keywords").value_or("");
  q.auto_granted = opt_bool(in, "AutoGranted").value_or(false);
  q.auto_granted_value = opt_integer(in, "AutoGrantedValue");
  const bool has_test = opt_string(in, "Test").has_value();
  opt_string(in, "AnswerKey");
  opt_integer(in, "RetryDelayInSeconds");
  opt_integer(in, "TestDurationInSeconds");
  check_length("Name", q.name, 1, 256);
  check_length("Description", q.description, 1, 2000);
  check_length("Keywords", q.keywords, 0, 1000);
  if (q.status != "Active" && q.status != "Inactive")
    throw invalid("QualificationTypeStatus must be Active or Inactive.");
  if (q.auto_granted && !q.auto_granted_value) q.auto_granted_value = 1;
  for (const QualificationType& other : qualification_types)
    if (other.name == q.name)
      throw request_error("QualificationTypeAlreadyExists",
                          "You have already created a QualificationType with this name. A "
                          "QualificationType's name must be unique among all of the "
                          "QualificationTypes created by the same user.");
  q.requestable = q.auto_granted || has_test;
  q.id = random_id(30);
  q.created_at = c.now;
  qualification_types.push_back(std::move(q));
  return {{"QualificationType", qualification_type_json(qualification_types.back())}};
}

json State::list_types(const json& in, const Call& /*c*/) {
  const auto must_be_requestable = opt_bool(in, "MustBeRequestable");
  if (!must_be_requestable) missing("MustBeRequestable");
  opt_bool(in, "MustBeOwnedByCaller");  // every type here is the caller's
  const std::string query = lowercase(opt_string(in, "Query").value_or(""));
  std::vector<const QualificationType*> listed;
  for (const QualificationType& q : qualification_types) {
    if (*must_be_requestable && !q.requestable) continue;
    const std::string text = lowercase(q.name + "\n" + q.description + "\n" + q.keywords);
    if (!query.empty() && text.find(query) == std::string::npos) continue;
    listed.push_back(&q);
  }
  json out = json::object();
  const auto [begin, end] = page(in, "ListQualificationTypes",
                                 json{*must_be_requestable, query}.dump(), listed.size(), out);
  out["QualificationTypes"] = json::array();
  for (std::size_t i = begin; i < end; ++i)
    out["QualificationTypes"].push_back(qualification_type_json(*listed[i]));
  return out;
}

json State::associate(const json& in, const Call& /*c*/) {
  const std::string type_id = need_string(in, "QualificationTypeId");
  const std::string worker = need_string(in, "WorkerId");
  const long long value = opt_integer(in, "IntegerValue").value_or(1);
  opt_bool(in, "SendNotification");
  check_length("WorkerId", worker, 1, 64);
  QualificationType* q = find_type(type_id);
  if (!q)
    throw request_error("QualificationTypeDoesNotExist",
                        "QualificationType " + type_id + " does not exist.");
  q->workers[worker] = value;
  return json::object();
}

json State::state_json(double now) const {
  json s = {{"HITs", json::array()},
            {"Assignments", json::array()},
            {"Bonuses", json::array()},
            {"Blocks", json::array()},
            {"Notifications", json::array()},
            {"Balance", balance_},
            {"Calls", calls},
            {"RefusedSignatures", refused},
            {"QualifiedWorkers", json::object()}};
  for (const Hit& h : hits) {
    json j = hit_json(h, now);
    j["UniqueRequestToken"] = h.info.unique_request_token;
    s["HITs"].push_back(std::move(j));
  }
  for (const Assignment& a : assignments) s["Assignments"].push_back(assignment_json(a));
  for (const Bonus& b : bonuses)
    s["Bonuses"].push_back({{"WorkerId", b.worker},
                            {"AssignmentId", b.assignment},
                            {"BonusAmount", b.amount},
                            {"Reason", b.reason},
                            {"UniqueRequestToken", b.token},
                            {"GrantTime", b.at}});
  for (const Block& b : blocks)
    s["Blocks"].push_back({{"WorkerId", b.worker}, {"Reason", b.reason}});
  for (const Notification& n : notifications)
    s["Notifications"].push_back(
        {{"Subject", n.subject}, {"MessageText", n.message}, {"WorkerIds", n.workers}});
  for (const QualificationType& q : qualification_types) {
    json workers = json::array();
    for (const auto& [w, v] : q.workers) workers.push_back(w);
    s["QualifiedWorkers"][q.id] = workers;
  }
  return s;
}

// --- The signature check: SigV4 as AWS checks it, recomputed with sigv4.hpp.

const char* const signature_mismatch =
    "The request signature we calculated does not match the signature you provided. Check your "
    "AWS Secret Access Key and signing method. Consult the service documentation for details.";

// nullopt when the request is signed with the double's credentials; else the refusal.
std::optional<ApiError> check_signature(const HttpRequest& req, const Options& options,
                                        double now) {
  auto refuse = [](const char* type, std::string message) {
    return ApiError(400, type, std::move(message));
  };
  const auto auth_field = req.find(http::field::authorization);
  if (auth_field == req.end())
    return refuse("MissingAuthenticationTokenException", "Missing Authentication Token");
  const std::string_view auth = view(auth_field->value());
  constexpr std::string_view algorithm = "AWS4-HMAC-SHA256 ";
  if (!auth.starts_with(algorithm))
    return refuse("IncompleteSignatureException",
                  "Authorization header requires the AWS4-HMAC-SHA256 algorithm.");

  std::map<std::string, std::string, std::less<>> params;  // Credential, SignedHeaders, Signature
  std::string_view rest = auth.substr(algorithm.size());
  while (!rest.empty()) {
    const std::size_t comma = rest.find(',');
    const std::string_view part = trim(rest.substr(0, comma));
    rest = comma == std::string_view::npos ? std::string_view() : rest.substr(comma + 1);
    const std::size_t eq = part.find('=');
    if (eq != std::string_view::npos)
      params[std::string(part.substr(0, eq))] = std::string(part.substr(eq + 1));
  }
  std::string incomplete;
  for (const char* p : {"Credential", "SignedHeaders", "Signature"})
    if (params[p].empty())
      incomplete += std::string("Authorization header requires '") + p + "' parameter. ";
  if (!incomplete.empty()) return refuse("IncompleteSignatureException", incomplete);

  std::vector<std::string> scope;  // AKID/DATE/REGION/SERVICE/aws4_request
  for (std::string_view c = params["Credential"];;) {
    const std::size_t slash = c.find('/');
    scope.emplace_back(c.substr(0, slash));
    if (slash == std::string_view::npos) break;
    c.remove_prefix(slash + 1);
  }
  if (scope.size() != 5)
    return refuse("IncompleteSignatureException",
                  "Credential must have exactly 5 slash-delimited elements, e.g. "
                  "keyid/date/region/service/term, got " +
                      std::to_string(scope.size()) + ".");
  if (scope[0] != options.access_key_id)
    return refuse("UnrecognizedClientException",
                  "The security token included in the request is invalid.");
  if (scope[2] != "us-east-1")
    return refuse("InvalidSignatureException",
                  "Credential should be scoped to a valid region, not '" + scope[2] + "'. ");
  if (scope[3] != "mturk-requester")
    return refuse("InvalidSignatureException",
                  "Credential should be scoped to correct service: 'mturk-requester'. ");
  if (scope[4] != "aws4_request")
    return refuse("InvalidSignatureException",
                  "Credential should be scoped with a valid terminator: 'aws4_request', not '" +
                      scope[4] + "'. ");

  const auto date_field = req.find("X-Amz-Date");
  if (date_field == req.end())
    return refuse("IncompleteSignatureException",
                  "Authorization header requires existence of either a 'X-Amz-Date' or a 'Date' "
                  "header.");
  const std::string amz_date(view(date_field->value()));
  const auto signed_at = parse_amz_time(amz_date);
  if (!signed_at)
    return refuse("IncompleteSignatureException",
                  "X-Amz-Date must be in the ISO 8601 basic format YYYYMMDD'T'HHMMSS'Z'.");
  if (amz_date.substr(0, 8) != scope[1])
    return refuse("InvalidSignatureException",
                  "Date in Credential scope does not match YYYYMMDD from ISO-8601 version of date "
                  "from HTTP: '" +
                      scope[1] + "' != '" + amz_date.substr(0, 8) + "', from '" + amz_date + "'.");
  if (*signed_at < now - skew_limit_s)
    return refuse("InvalidSignatureException",
                  "Signature expired: " + amz_date + " is now earlier than " +
                      amz_time_of(now - skew_limit_s) + " (" + amz_time_of(now) + " - 15 min.)");
  if (*signed_at > now + skew_limit_s)
    return refuse("InvalidSignatureException",
                  "Signature not yet current: " + amz_date + " is still later than " +
                      amz_time_of(now + skew_limit_s) + " (" + amz_time_of(now) + " + 15 min.)");

  std::set<std::string, std::less<>> signed_names;
  for (std::string_view s = params["SignedHeaders"];;) {
    const std::size_t semi = s.find(';');
    signed_names.insert(std::string(s.substr(0, semi)));
    if (semi == std::string_view::npos) break;
    s.remove_prefix(semi + 1);
  }
  if (!signed_names.contains("host"))
    return refuse("InvalidSignatureException",
                  "'Host' or ':authority' must be a 'SignedHeader' in the AWS Authorization.");
  if (!signed_names.contains("x-amz-date"))
    return refuse("InvalidSignatureException",
                  "'X-Amz-Date' must be a 'SignedHeader' in the AWS Authorization.");

  // The request as the client signed it: only the headers it says it signed.
  sigv4::Request r;
  r.method = std::string(view(req.method_string()));
  const std::string_view target = view(req.target());
  const std::size_t q = target.find('?');
  r.path = std::string(target.substr(0, q));
  r.query = q == std::string_view::npos ? "" : std::string(target.substr(q + 1));
  for (const auto& f : req)
    if (signed_names.contains(lowercase(view(f.name_string()))))
      r.headers.push_back({std::string(view(f.name_string())), std::string(view(f.value()))});
  r.body = req.body();
  std::string expected;
  try {
    expected =
        sigv4::authorization_header(r, {options.access_key_id, options.secret_access_key, ""},
                                    {"us-east-1", "mturk-requester"}, amz_date);
  } catch (const std::exception&) {
    return refuse("InvalidSignatureException", signature_mismatch);
  }
  const bool same = expected.size() == auth.size() &&
                    CRYPTO_memcmp(expected.data(), auth.data(), auth.size()) == 0;
  if (!same) return refuse("InvalidSignatureException", signature_mismatch);
  return std::nullopt;
}

// The operation named by X-Amz-Target (the whole header when it is not MTurk's).
std::string operation_of(const HttpRequest& req) {
  const std::string_view target = view(req["X-Amz-Target"]);
  return std::string(target.starts_with(target_prefix) ? target.substr(target_prefix.size())
                                                       : target);
}

bool matches(const std::string& wanted, const std::string& operation) {
  return wanted.empty() || wanted == operation;
}

struct Outcome {
  HttpResponse response;
  bool stall = false;  // hold the connection, never answer
};

Outcome respond(http::status status, std::string_view content_type, const json& body,
                const std::string& request_id) {
  Outcome o;
  o.response.result(status);
  o.response.set(http::field::content_type, content_type);
  o.response.set("x-amzn-RequestId", request_id);
  o.response.set(http::field::date, http_date());
  o.response.body() = body.dump();
  return o;
}

Outcome api_error(const ApiError& e, const std::string& request_id) {
  return respond(static_cast<http::status>(e.status), json_type, error_body(e), request_id);
}

// Removes the stream from the set of open ones when the session ends, however it ends.
struct Registration {
  std::set<beast::tcp_stream*>& set;
  beast::tcp_stream* stream;
  Registration(std::set<beast::tcp_stream*>& s, beast::tcp_stream* t) : set(s), stream(t) {
    set.insert(stream);
  }
  Registration(const Registration&) = delete;
  Registration& operator=(const Registration&) = delete;
  ~Registration() { set.erase(stream); }
};

}  // namespace

struct FakeMturk::Impl {
  explicit Impl(Options o);
  ~Impl();
  Impl(const Impl&) = delete;
  Impl& operator=(const Impl&) = delete;

  Outcome handle(const HttpRequest& req);
  Outcome api(const HttpRequest& req);
  Outcome control(const HttpRequest& req, std::string_view path);
  net::awaitable<void> listen();
  net::awaitable<void> session(tcp::socket socket);
  std::string request_id() {
    const std::lock_guard lock(mu);
    return state.request_id();
  }
  void close_all();       // on the I/O thread
  void release_stalls();  // on the I/O thread

  const Options options;
  mutable std::mutex mu;
  State state;                           // under mu
  std::set<beast::tcp_stream*> open;     // I/O thread only
  std::set<net::steady_timer*> stalled;  // I/O thread only
  bool closing = false;                  // I/O thread only: close_all() ran
  net::io_context io;                    // destroyed after the thread stops, before the sets
  tcp::acceptor acceptor;
  unsigned short port = 0;
  std::thread thread;
};

FakeMturk::Impl::Impl(Options o) : options(std::move(o)), state(options), acceptor(io) {
  const tcp::endpoint at(net::ip::make_address("127.0.0.1"), options.port);
  acceptor.open(at.protocol());
  acceptor.set_option(net::socket_base::reuse_address(true));
  acceptor.bind(at);
  acceptor.listen();
  port = acceptor.local_endpoint().port();
  net::co_spawn(io, listen(), net::detached);
  thread = std::thread([this] { io.run(); });
}

FakeMturk::Impl::~Impl() {
  net::post(io, [this] { close_all(); });
  thread.join();  // run() returns once every session has ended
}

void FakeMturk::Impl::close_all() {
  boost::system::error_code ignored;
  closing = true;
  acceptor.close(ignored);
  for (net::steady_timer* t : stalled) t->cancel();
  for (beast::tcp_stream* s : open) s->socket().close(ignored);
}

void FakeMturk::Impl::release_stalls() {
  for (net::steady_timer* t : stalled) t->cancel();
}

net::awaitable<void> FakeMturk::Impl::listen() {
  for (;;) {
    boost::system::error_code ec;
    tcp::socket socket =
        co_await acceptor.async_accept(net::redirect_error(net::use_awaitable, ec));
    if (!acceptor.is_open()) co_return;
    if (ec) {  // out of descriptors, say: wait a little rather than spin
      net::steady_timer pause(io, std::chrono::milliseconds(50));
      co_await pause.async_wait(net::redirect_error(net::use_awaitable, ec));
      continue;
    }
    net::co_spawn(io, session(std::move(socket)), net::detached);
  }
}

net::awaitable<void> FakeMturk::Impl::session(tcp::socket socket) {
  beast::tcp_stream stream(std::move(socket));
  const Registration registration(open, &stream);
  if (closing) co_return;  // accepted just before close_all(), started just after it
  beast::flat_buffer buffer;
  boost::system::error_code ec;
  for (;;) {
    http::request_parser<http::string_body> parser;
    parser.body_limit(max_body_bytes);
    stream.expires_after(idle_timeout);
    co_await http::async_read(stream, buffer, parser, net::redirect_error(net::use_awaitable, ec));
    if (ec == http::error::body_limit) {
      Outcome o = respond(http::status::payload_too_large, "application/json",
                          {{"__type", "RequestEntityTooLargeException"},
                           {"message", "The request body is larger than 1 MiB."}},
                          request_id());
      o.response.keep_alive(false);
      o.response.prepare_payload();
      stream.expires_after(write_timeout);
      co_await http::async_write(stream, o.response, net::redirect_error(net::use_awaitable, ec));
      // Read what the client is still sending, so closing does not reset the
      // connection before it has read the 413.
      stream.socket().shutdown(tcp::socket::shutdown_send, ec);
      stream.expires_after(std::chrono::seconds(2));
      char sink[4096];
      while (!ec)
        co_await stream.async_read_some(net::buffer(sink),
                                        net::redirect_error(net::use_awaitable, ec));
      break;
    }
    if (ec) break;
    const HttpRequest req = parser.release();
    Outcome out = handle(req);
    if (out.stall) {
      net::steady_timer hold(io, net::steady_timer::time_point::max());
      stalled.insert(&hold);
      stream.expires_never();
      co_await hold.async_wait(net::redirect_error(net::use_awaitable, ec));
      stalled.erase(&hold);
      break;  // closed without an answer
    }
    out.response.version(req.version());
    out.response.keep_alive(req.keep_alive());
    out.response.prepare_payload();
    stream.expires_after(write_timeout);
    co_await http::async_write(stream, out.response, net::redirect_error(net::use_awaitable, ec));
    if (ec || !out.response.keep_alive()) break;
  }
  stream.socket().shutdown(tcp::socket::shutdown_both, ec);
  stream.socket().close(ec);
}

Outcome FakeMturk::Impl::handle(const HttpRequest& req) {
  const std::string_view target = view(req.target());
  const std::string_view path = target.substr(0, target.find('?'));
  try {
    if (path.starts_with("/_fake/")) return control(req, path);
    if (path == "/" && req.method() == http::verb::post) return api(req);
    return respond(http::status::not_found, json_type,
                   {{"__type", "UnknownOperationException"},
                    {"message", "The API is POST / (and the double's control is /_fake/)."}},
                   request_id());
  } catch (const std::exception& e) {
    return respond(http::status::internal_server_error, json_type,
                   {{"__type", "ServiceFault"},
                    {"Message", std::string("the test double failed: ") + e.what()},
                    {"TurkErrorCode", "AWS.MechanicalTurk.ServiceFault"}},
                   request_id());
  }
}

Outcome FakeMturk::Impl::api(const HttpRequest& req) {
  const std::lock_guard lock(mu);
  const Call c{static_cast<double>(now_ms()) / 1000.0, state.request_id()};
  const std::string operation = operation_of(req);
  ++state.calls[operation];
  try {
    if (auto refusal = check_signature(req, options, c.now)) {
      ++state.refused;
      throw *refusal;
    }
    if (!view(req["X-Amz-Target"]).starts_with(target_prefix))
      throw ApiError(400, "UnknownOperationException",
                     "X-Amz-Target must be MTurkRequesterServiceV20170117.<Operation>.");
    if (!view(req[http::field::content_type]).starts_with(json_type))
      throw serialization("The Content-Type must be application/x-amz-json-1.1.");
    for (auto it = state.faults.begin(); it != state.faults.end(); ++it) {
      if (!matches(it->operation, operation)) continue;
      Fault f = *it;
      if (--it->times <= 0) state.faults.erase(it);
      std::string message = f.message;
      if (message.empty())
        message = f.type == "ThrottlingException" ? "Rate exceeded"
                  : f.type == "ServiceFault" ? "We encountered an internal error. Please try again."
                                             : "Injected by the test double";
      throw ApiError(f.status, f.type, message, "AWS.MechanicalTurk." + f.type);
    }
    std::optional<bool> stall_apply;
    for (auto it = state.stalls.begin(); it != state.stalls.end(); ++it) {
      if (!matches(it->operation, operation)) continue;
      stall_apply = it->apply;
      state.stalls.erase(it);
      break;
    }
    const json in = json::parse(req.body(), nullptr, false);
    if (in.is_discarded() || !in.is_object()) {
      if (stall_apply) return {{}, true};
      throw serialization("The request body must be a JSON object.");
    }
    if (stall_apply) {
      if (*stall_apply) {
        try {
          state.call(operation, in, c);
        } catch (const ApiError&) {  // refused or not, the client never learns which
        }
      }
      return {{}, true};
    }
    Outcome o = respond(http::status::ok, json_type, state.call(operation, in, c), c.request_id);
    return o;
  } catch (const ApiError& e) {
    return api_error(e, c.request_id);
  }
}

Outcome FakeMturk::Impl::control(const HttpRequest& req, std::string_view path) {
  const std::string rid = request_id();  // before any lock below: the mutex is not recursive
  auto reply = [&rid](http::status status, const json& body) {
    return respond(status, "application/json", body, rid);
  };
  json in = json::object();
  if (!req.body().empty()) {
    in = json::parse(req.body(), nullptr, false);
    if (in.is_discarded() || !in.is_object())
      return reply(http::status::bad_request, {{"error", "the body must be a JSON object"}});
  }
  const bool post = req.method() == http::verb::post;
  try {
    const double now = static_cast<double>(now_ms()) / 1000.0;
    if (path == "/_fake/state" && req.method() == http::verb::get) {
      const std::lock_guard lock(mu);
      state.settle(now);
      return reply(http::status::ok, state.state_json(now));
    }
    if (path == "/_fake/accept" && post) {
      const std::lock_guard lock(mu);
      return reply(
          http::status::ok,
          {{"AssignmentId", state.accept(in.value("HITId", ""), in.value("WorkerId", ""), now)}});
    }
    if (path == "/_fake/submit" && post) {
      const std::lock_guard lock(mu);
      state.submit(in.value("AssignmentId", ""), in.value("Answer", "<QuestionFormAnswers/>"), now);
      return reply(http::status::ok, json::object());
    }
    if (path == "/_fake/fail" && post) {
      const std::lock_guard lock(mu);
      state.faults.push_back({in.value("Operation", ""), in.value("Times", 1),
                              in.value("Type", "ServiceFault"), in.value("Status", 500),
                              in.value("Message", "")});
      return reply(http::status::ok, json::object());
    }
    if (path == "/_fake/stall" && post) {
      const std::lock_guard lock(mu);
      state.stalls.push_back({in.value("Operation", ""), in.value("Apply", true)});
      return reply(http::status::ok, json::object());
    }
    if (path == "/_fake/release" && post) {
      release_stalls();  // we are on the I/O thread
      return reply(http::status::ok, json::object());
    }
  } catch (const std::exception& e) {  // accept's and submit's refusals, or a mistyped field
    return reply(http::status::bad_request, {{"error", e.what()}});
  }
  return reply(http::status::not_found,
               {{"error",
                 "the control routes are GET /_fake/state and POST /_fake/accept, "
                 "/_fake/submit, /_fake/fail, /_fake/stall, /_fake/release"}});
}

FakeMturk::FakeMturk(Options options) : impl_(std::make_unique<Impl>(std::move(options))) {}

FakeMturk::~FakeMturk() = default;

unsigned short FakeMturk::port() const { return impl_->port; }

std::string FakeMturk::endpoint() const {
  return "http://127.0.0.1:" + std::to_string(impl_->port);
}

std::string FakeMturk::accept(const std::string& hit, const std::string& worker) {
  const std::lock_guard lock(impl_->mu);
  return impl_->state.accept(hit, worker, static_cast<double>(now_ms()) / 1000.0);
}

void FakeMturk::submit(const std::string& assignment, const std::string& answer_xml) {
  const std::lock_guard lock(impl_->mu);
  impl_->state.submit(assignment, answer_xml, static_cast<double>(now_ms()) / 1000.0);
}

void FakeMturk::fail_next(const std::string& operation, int times, std::string type,
                          int http_status, std::string message) {
  if (times <= 0) return;
  const std::lock_guard lock(impl_->mu);
  impl_->state.faults.push_back(
      {operation, times, std::move(type), http_status, std::move(message)});
}

void FakeMturk::stall_next(const std::string& operation, bool apply) {
  const std::lock_guard lock(impl_->mu);
  impl_->state.stalls.push_back({operation, apply});
}

void FakeMturk::release_stalls() {
  Impl* impl = impl_.get();
  net::post(impl->io, [impl] { impl->release_stalls(); });
}

std::vector<HitInfo> FakeMturk::hits() const {
  const std::lock_guard lock(impl_->mu);
  const double now = static_cast<double>(now_ms()) / 1000.0;
  impl_->state.settle(now);
  std::vector<HitInfo> out;
  for (const Hit& h : impl_->state.hits) out.push_back(impl_->state.info_of(h, now));
  return out;
}

std::vector<AssignmentInfo> FakeMturk::assignments() const {
  const std::lock_guard lock(impl_->mu);
  impl_->state.settle(static_cast<double>(now_ms()) / 1000.0);
  std::vector<AssignmentInfo> out;
  for (const Assignment& a : impl_->state.assignments) out.push_back(a.info);
  return out;
}

std::vector<Bonus> FakeMturk::bonuses() const {
  const std::lock_guard lock(impl_->mu);
  return impl_->state.bonuses;
}

std::vector<Block> FakeMturk::blocks() const {
  const std::lock_guard lock(impl_->mu);
  return impl_->state.blocks;
}

std::vector<Notification> FakeMturk::notifications() const {
  const std::lock_guard lock(impl_->mu);
  return impl_->state.notifications;
}

std::map<std::string, std::set<std::string>> FakeMturk::qualified_workers() const {
  const std::lock_guard lock(impl_->mu);
  std::map<std::string, std::set<std::string>> out;
  for (const QualificationType& q : impl_->state.qualification_types) {
    auto& workers = out[q.id];
    for (const auto& [w, v] : q.workers) workers.insert(w);
  }
  return out;
}

double FakeMturk::balance_usd() const {
  const std::lock_guard lock(impl_->mu);
  return impl_->state.balance();
}

std::map<std::string, int> FakeMturk::calls() const {
  const std::lock_guard lock(impl_->mu);
  return impl_->state.calls;
}

int FakeMturk::refused_signatures() const {
  const std::lock_guard lock(impl_->mu);
  return impl_->state.refused;
}

}  // namespace fake_mturk
