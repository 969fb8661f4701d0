// What the MTurk Requester API answers, read without a socket: the error an
// answer other than 200 states, the JSON object a 200 answer must be, and the
// typed views of it that the client's operations return (client.hpp). Pure
// functions of the answer's text, so that a test and the fuzzer
// (tests/fuzz/mturk_response_fuzz.cpp) read every answer the client could.
//
// Every failure is an ApiError: a view of an answer that does not have the
// API's shape is type "BadAnswer" with HTTP status 200, never another exception.
#pragma once

#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace crowddrone::server::mturk {

/// The API refused a call (or no answer came after every retry).
struct ApiError : std::runtime_error {
  ApiError(std::string operation, int http_status, std::string type, std::string message,
           std::string request_id);
  std::string operation;
  int http_status = 0;  ///< 0: no answer (network)
  std::string type;     ///< RequestError, ServiceFault, InvalidSignatureException, ...; "network"
  std::string message;  ///< the API's Message
  std::string request_id;
  /// SendBonus (or CreateHIT) refused because its UniqueRequestToken was
  /// already used: what was asked was done by the earlier call.
  bool token_already_used() const;
};

// The API's shapes, as far as CrowdDrone uses them. Times are unix seconds.

struct Hit {
  std::string id, type_id, group_id, title, status;  ///< status: Assignable, Unassignable, ...
  std::string question;
  int max_assignments = 0;
  double reward_usd = 0;
  double created_at = 0, expires_at = 0;
  int pending = 0, available = 0, completed = 0;  ///< NumberOfAssignments*
};

struct Assignment {
  std::string id, worker, hit, status;  ///< status: Submitted, Approved, Rejected
  std::string answer;                   ///< the QuestionFormAnswers XML
  double accepted_at = 0, submitted_at = 0;
};

struct Balance {
  double available_usd = 0;
  double on_hold_usd = 0;
};

struct WorkerBlock {
  std::string worker, reason;
};

struct NotifyFailure {
  std::string worker, code, message;
};

/// One page of a List* operation; `next_token` is "" on the last page.
template <class T>
struct Page {
  std::vector<T> items;
  std::string next_token;
};

/// The error of an answer other than 200, as the API states it in `body`
/// (__type, its namespace dropped, and Message), or one made of the status
/// when the body says nothing.
ApiError answer_error(const std::string& operation, int http_status, std::string_view body,
                      const std::string& request_id);

/// The JSON object of a 200 answer; throws ApiError "BadAnswer" when `body` is not one.
nlohmann::json answer_object(const std::string& operation, std::string_view body,
                             const std::string& request_id);

/// The typed views of an answer object. Each throws ApiError "BadAnswer"
/// (naming `operation`) for an answer without the API's shape.
Hit hit_answer(const std::string& operation, const nlohmann::json& answer);  ///< {"HIT":{..}}
Page<Hit> hits_page(const nlohmann::json& answer);                           ///< ListHITs
Page<Assignment> assignments_page(const nlohmann::json& answer);     ///< ListAssignmentsForHIT
Page<WorkerBlock> worker_blocks_page(const nlohmann::json& answer);  ///< ListWorkerBlocks
std::vector<NotifyFailure> notify_failures(const nlohmann::json& answer);  ///< NotifyWorkers
Balance balance_answer(const nlohmann::json& answer);                      ///< GetAccountBalance
/// ListQualificationTypes: the id of the type named `name`, or "" when none is.
std::string qualification_type_named(const nlohmann::json& answer, const std::string& name);
/// CreateQualificationType: the new type's id.
std::string created_qualification_type(const nlohmann::json& answer);

}  // namespace crowddrone::server::mturk
