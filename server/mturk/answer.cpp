// The API's answers (answer.hpp): errors, the 200 answer's object, and the
// typed views the client's operations return.
#include "server/mturk/answer.hpp"

#include <limits>

namespace crowddrone::server::mturk {

namespace {

using json = nlohmann::json;

// Numbers the API sends as numbers (times, counts) or strings (amounts).
double number(const json& j, const char* key) {
  if (!j.contains(key) || j[key].is_null()) return 0;
  const json& v = j[key];
  if (v.is_number()) return v.get<double>();
  if (v.is_string()) return std::stod(v.get<std::string>());
  throw std::invalid_argument(std::string(key) + " is not a number");
}
// Counts (MaxAssignments, NumberOfAssignments*): numbers an int holds; 81e10 is no answer.
int count(const json& j, const char* key) {
  const double d = number(j, key);
  if (!(d >= std::numeric_limits<int>::min() && d <= std::numeric_limits<int>::max()))
    throw std::invalid_argument(std::string(key) + " is not a count");
  return static_cast<int>(d);
}
std::string text(const json& j, const char* key) {
  if (!j.contains(key) || j[key].is_null()) return {};
  if (!j[key].is_string()) throw std::invalid_argument(std::string(key) + " is not a string");
  return j[key].get<std::string>();
}

Hit hit_of(const json& j) {
  Hit h;
  h.id = text(j, "HITId");
  h.type_id = text(j, "HITTypeId");
  h.group_id = text(j, "HITGroupId");
  h.title = text(j, "Title");
  h.status = text(j, "HITStatus");
  h.question = text(j, "Question");
  h.max_assignments = count(j, "MaxAssignments");
  h.reward_usd = number(j, "Reward");
  h.created_at = number(j, "CreationTime");
  h.expires_at = number(j, "Expiration");
  h.pending = count(j, "NumberOfAssignmentsPending");
  h.available = count(j, "NumberOfAssignmentsAvailable");
  h.completed = count(j, "NumberOfAssignmentsCompleted");
  return h;
}

Assignment assignment_of(const json& j) {
  Assignment a;
  a.id = text(j, "AssignmentId");
  a.worker = text(j, "WorkerId");
  a.hit = text(j, "HITId");
  a.status = text(j, "AssignmentStatus");
  a.answer = text(j, "Answer");
  a.accepted_at = number(j, "AcceptTime");
  a.submitted_at = number(j, "SubmitTime");
  return a;
}

// A typed view of an answer that does not have the API's shape.
template <class F>
auto parsed(const std::string& operation, F&& f) {
  try {
    return f();
  } catch (const std::exception& e) {
    throw ApiError(operation, 200, "BadAnswer", std::string("unexpected answer: ") + e.what(), "");
  }
}

// One page of a List* operation: `key`'s array, each element by `of`, and NextToken.
template <class T, class Of>
Page<T> page_of(const std::string& operation, const json& a, const char* key, Of&& of) {
  return parsed(operation, [&] {
    Page<T> page;
    for (const json& x : a.value(key, json::array())) page.items.push_back(of(x));
    page.next_token = text(a, "NextToken");
    return page;
  });
}

}  // namespace

ApiError::ApiError(std::string op, int status, std::string t, std::string m, std::string id)
    : std::runtime_error("MTurk " + op + ": " + t + ": " + m +
                         (status > 0 ? " (HTTP " + std::to_string(status) +
                                           (id.empty() ? "" : ", request " + id) + ")"
                                     : "") +
                         (t == "InvalidSignatureException" || t == "UnrecognizedClientException"
                              ? "; check the access key and secret (AWS_ACCESS_KEY_ID, "
                                "AWS_SECRET_ACCESS_KEY or the profile in the credentials file)"
                              : "")),
      operation(std::move(op)),
      http_status(status),
      type(std::move(t)),
      message(std::move(m)),
      request_id(std::move(id)) {}

bool ApiError::token_already_used() const {
  return type == "RequestError" && message.find("UniqueRequestToken") != std::string::npos;
}

// __type may carry a namespace ("com.amazonaws...#RequestError"); Message is
// spelled "message" by AWS's own authentication errors.
ApiError answer_error(const std::string& operation, int http_status, std::string_view body,
                      const std::string& request_id) {
  const json j = json::parse(body, nullptr, /*allow_exceptions=*/false);
  std::string type, message;
  if (j.is_object()) {
    if (j.contains("__type") && j["__type"].is_string()) type = j["__type"].get<std::string>();
    for (const char* key : {"Message", "message"})
      if (message.empty() && j.contains(key) && j[key].is_string())
        message = j[key].get<std::string>();
  }
  if (const auto hash = type.rfind('#'); hash != std::string::npos) type = type.substr(hash + 1);
  if (type.empty())
    type = http_status >= 500 ? "ServiceUnavailable" : "HTTP" + std::to_string(http_status);
  if (message.empty()) message = "HTTP " + std::to_string(http_status) + " with no message";
  return ApiError(operation, http_status, type, message, request_id);
}

json answer_object(const std::string& operation, std::string_view body,
                   const std::string& request_id) {
  json answer = json::parse(body, nullptr, /*allow_exceptions=*/false);
  if (!answer.is_object())
    throw ApiError(operation, 200, "BadAnswer", "the answer is not a JSON object", request_id);
  return answer;
}

Hit hit_answer(const std::string& operation, const json& answer) {
  return parsed(operation, [&] { return hit_of(answer.at("HIT")); });
}

Page<Hit> hits_page(const json& answer) { return page_of<Hit>("ListHITs", answer, "HITs", hit_of); }

Page<Assignment> assignments_page(const json& answer) {
  return page_of<Assignment>("ListAssignmentsForHIT", answer, "Assignments", assignment_of);
}

Page<WorkerBlock> worker_blocks_page(const json& answer) {
  return page_of<WorkerBlock>("ListWorkerBlocks", answer, "WorkerBlocks", [](const json& b) {
    return WorkerBlock{text(b, "WorkerId"), text(b, "Reason")};
  });
}

std::vector<NotifyFailure> notify_failures(const json& answer) {
  return parsed("NotifyWorkers", [&] {
    std::vector<NotifyFailure> failures;
    for (const json& f : answer.value("NotifyWorkersFailureStatuses", json::array()))
      failures.push_back({text(f, "WorkerId"), text(f, "NotifyWorkersFailureCode"),
                          text(f, "NotifyWorkersFailureMessage")});
    return failures;
  });
}

Balance balance_answer(const json& answer) {
  return parsed("GetAccountBalance", [&] {
    return Balance{number(answer, "AvailableBalance"), number(answer, "OnHoldBalance")};
  });
}

std::string qualification_type_named(const json& answer, const std::string& name) {
  return parsed("ListQualificationTypes", [&] {
    for (const json& q : answer.value("QualificationTypes", json::array()))
      if (text(q, "Name") == name) return text(q, "QualificationTypeId");
    return std::string();
  });
}

std::string created_qualification_type(const json& answer) {
  return parsed("CreateQualificationType",
                [&] { return text(answer.at("QualificationType"), "QualificationTypeId"); });
}

}  // namespace crowddrone::server::mturk
