// A test double of the MTurk Requester API (2017-01-17): a loopback HTTP
// server that keeps HITs, assignments, bonuses, blocks, notifications and
// qualifications in memory, checks every request's SigV4 signature with the
// test credentials, and answers with the API's JSON shapes and error types
// (JSON 1.1 over POST /, `X-Amz-Target: MTurkRequesterServiceV20170117.Op`).
// AWS's own JavaScript SDK is run against it (tests/mturk/sdk_check.mjs), so
// a client that works here speaks the protocol as the SDK does.
//
// Workload: a test's few hundred calls at most; every call takes one mutex,
// and one I/O thread serves every connection (a stalled one blocks nobody).
//
// The workers' side is what MTurk's website does: a test calls accept() and
// submit() (or POSTs to /_fake/accept and /_fake/submit, unsigned, on the same
// port). Faults are injected with fail_next() and stall_next(); every method
// is thread-safe and every snapshot is a copy.
//
// State of a HIT (computed from the clock, as MTurk does):
//   Assignable    not expired and a slot free (max - pending - submitted > 0)
//   Unassignable  expired or full, with an assignment still being worked on
//   Reviewable    expired or full, nobody working on it
//   Disposed      after DeleteHIT (it leaves ListHITs; GetHIT still finds it)
// An assignment is Accepted (being worked on, not listed by the API), then
// Submitted, then Approved (by call, or by itself at AutoApprovalTime) or
// Rejected; one not submitted by its Deadline is Abandoned and frees its slot.
#pragma once

#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <vector>

namespace fake_mturk {

struct Options {
  std::string access_key_id = "AKIDFAKEMTURK";
  std::string secret_access_key = "fake/secret/for/tests";
  double balance_usd = 10000.0;  // AvailableBalance; CreateHIT spends reward*max_assignments*1.2,
                                 // SendBonus bonus*1.2 (MTurk's 20% fee); nothing is refunded
  unsigned short port = 0;       // 0: an ephemeral port (the binary's --port)
};

struct Bonus {
  std::string worker, assignment, amount, reason, token;
  double at;  // GrantTime, epoch seconds
};

struct Block {
  std::string worker, reason;
};

struct Notification {
  std::string subject, message;
  std::vector<std::string> workers;  // those it reached (not blocked, known to the requester)
};

// A copy of the double's state for one HIT. status: Assignable, Unassignable,
// Reviewable or Disposed (computed from the clock when the copy is taken).
struct HitInfo {
  std::string id, type_id, title, description, keywords, question, reward, status;
  int max_assignments = 0, duration_s = 0, auto_approval_s = 0;
  double created_at = 0, expires_at = 0;      // epoch seconds
  nlohmann::json qualification_requirements;  // as received (null when none)
  std::string unique_request_token;
};

// status: Accepted or Abandoned (the workers' side, never listed by the API),
// then Submitted, Approved or Rejected. Times in epoch seconds, 0 = not yet.
struct AssignmentInfo {
  std::string id, hit, worker, status, answer, feedback;
  double accepted_at = 0, submitted_at = 0;
};

class FakeMturk {
 public:
  explicit FakeMturk(Options options = {});  // listens on 127.0.0.1, an ephemeral port, own thread
  ~FakeMturk();  // stops, joins; a stalled request is released (connection closed)
  FakeMturk(const FakeMturk&) = delete;
  FakeMturk& operator=(const FakeMturk&) = delete;

  unsigned short port() const;
  std::string endpoint() const;  // "http://127.0.0.1:PORT"

  // The workers' side (what MTurk's website does when a worker accepts / submits):
  // accept() returns the new assignment's id; throws std::runtime_error if the
  // HIT is unknown or not Assignable (expired, full), the worker is blocked or
  // already has an assignment of it, or fails a QualificationRequirement on
  // one of the double's own qualification types (DoesNotExist on one the
  // worker has, Exists or a comparison on one the worker lacks). MTurk's system
  // qualifications (approval rate, locale, ...) always pass.
  std::string accept(const std::string& hit, const std::string& worker);
  // Throws std::runtime_error unless the assignment is Accepted and within its Deadline.
  void submit(const std::string& assignment,
              const std::string& answer_xml = "<QuestionFormAnswers/>");

  // Faults, consumed in order by the next matching calls ("" = any operation),
  // after the signature is checked (a refused signature consumes nothing):
  // e.g. ("", 2, "ThrottlingException", 400), ("SendBonus", 1, "ServiceFault", 500).
  // RequestError and ServiceFault answer {"__type","Message","TurkErrorCode"},
  // any other type {"__type","message"}, as AWS does.
  void fail_next(const std::string& operation, int times, std::string type, int http_status,
                 std::string message = "");
  // The next call of `operation` ("" = any): applied (when apply) or not, then
  // its response is never sent (the connection is held until the double is
  // destroyed or release_stalls()): what a client sees when it crashes or the
  // network dies mid-call. A pending fail_next() takes precedence.
  void stall_next(const std::string& operation, bool apply);
  void release_stalls();  // close the held connections (asynchronously, on the I/O thread)

  // Snapshots (thread-safe copies):
  std::vector<HitInfo> hits() const;                // in creation order, Disposed ones too
  std::vector<AssignmentInfo> assignments() const;  // in acceptance order, every status
  std::vector<Bonus> bonuses() const;
  std::vector<Block> blocks() const;
  std::vector<Notification> notifications() const;
  // qualification type id -> workers
  std::map<std::string, std::set<std::string>> qualified_workers() const;
  double balance_usd() const;
  // operation -> requests received (signed or not, failed or not)
  std::map<std::string, int> calls() const;
  int refused_signatures() const;  // requests refused for their credentials or signature

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace fake_mturk
