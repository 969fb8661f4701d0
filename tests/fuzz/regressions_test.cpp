// What the fuzzers of tests/fuzz found, one test each, with the input that
// found it (the same input is kept in tests/fuzz/corpus/NAME/ as
// regression-*, so the fuzzer replays it on every run too).
#include <catch2/catch.hpp>
#include <cstdint>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include "aggregators/aggregator.hpp"
#include "server/base/config.hpp"
#include "server/cli/vote_lines.hpp"
#include "server/mturk/answer.hpp"
#include "server/study/token.hpp"

using namespace crowddrone::server;
using namespace std::string_literals;
namespace agg = crowddrone::agg;
namespace mturk = crowddrone::server::mturk;

namespace {

// The secret of tests/fuzz/session_token_fuzz.cpp.
constexpr std::string_view secret = "fuzz-secret-0123456789abcdef";

// An aggregator that only notes the times it is called at.
class TimesAggregator final : public agg::Aggregator {
 public:
  void advance(double t_s, agg::DecisionSink&) override { times.push_back(t_s); }
  void vote(double t_s, agg::MemberId, agg::Action, agg::DecisionSink&) override {
    times.push_back(t_s);
  }
  void leave(double t_s, agg::MemberId, agg::DecisionSink&) override { times.push_back(t_s); }
  agg::Snapshot snapshot() const override { return {}; }
  std::string_view name() const override { return "times"; }
  std::vector<double> times;
};

struct NoSink final : agg::DecisionSink {
  void decide(double, agg::Decision) override { ++decisions; }
  int decisions = 0;
};

}  // namespace

// session_token, corpus/session_token/regression-twenty-chars: a token whose
// expiry is 20 characters long (a negative one: "-5260204364762054656.<mac>")
// was refused before it expired, since the check allowed 19.
TEST_CASE("a token with the longest expiry checks until it expires", "[fuzz][study]") {
  const std::int64_t expires = -5260204364762054656;
  const std::string token = study::make_token(secret, "W2", "A2", expires);
  CHECK(token.find('.') == 20);
  CHECK(study::check_token(secret, "W2", "A2", token, -9194939214993411279));
  CHECK_FALSE(study::check_token(secret, "W2", "A2", token, expires));
  const std::int64_t lowest = std::numeric_limits<std::int64_t>::min();
  CHECK(study::check_token(secret, "W", "A", study::make_token(secret, "W", "A", lowest + 1),
                           lowest));
}

// session_token, corpus/session_token/regression-leading-zero: a '0' put in
// front of the expiry ("020133424.<mac>") still checked, so one token had
// many spellings.
TEST_CASE("a token has one spelling: no zero before its expiry", "[fuzz][study]") {
  const std::string token = study::make_token(secret, "", "", 20133424);
  REQUIRE(study::check_token(secret, "", "", token, -2132954262354381727));
  CHECK_FALSE(study::check_token(secret, "", "", "0" + token, -2132954262354381727));
  CHECK_FALSE(study::check_token(secret, "", "", "00" + token, 0));
  const std::string negative = study::make_token(secret, "W", "A", -5);
  REQUIRE(study::check_token(secret, "W", "A", negative, -10));
  CHECK_FALSE(study::check_token(secret, "W", "A", "-0" + negative.substr(1), -10));
  CHECK_FALSE(study::check_token(secret, "W", "A", "+" + token, 0));
}

// aggregate_jsonl, corpus/aggregate_jsonl/regression-far-time (a timeout): a
// line at t = 1e98 made the aggregator hold every election up to it, one per
// 2 s window, so `crowddrone aggregate` never ended. Such a line is bad now.
TEST_CASE("a vote line too far in time is bad, not a command that never ends", "[fuzz][cli]") {
  const double max_t_s = max_vote_time_s(agg::Params{});
  CHECK(max_t_s == 2e6);
  std::istringstream in(R"({"t": 0.5, "worker": "w1", "action": "forward"}
{"t": 1e98, "worker": "w2", "action": "left"}
{"t": 2000000, "worker": "w2", "action": "left"}
{"t": 2000000.5, "worker": "w2", "type": "leave"}
)");
  TimesAggregator times;
  NoSink sink;
  std::ostringstream errors;
  const VoteLinesRead read = read_vote_lines(in, times, max_t_s, sink, errors);
  CHECK(read.lines == 4);
  CHECK(read.bad == 2);
  REQUIRE(times.times == std::vector<double>{0.5, 2e6});  // before Leader, which would not end
  CHECK(errors.str() ==
        "line 2: field 't' must be at most 2000000.0 (a million election windows); skipped\n"
        "line 4: field 't' must be at most 2000000.0 (a million election windows); skipped\n");

  // The fuzzer's input itself, through Leader (its first byte '1'), ends.
  std::istringstream found(
      "{\"t\": 0.5, \"worker\": \"w1\", \"actaon\": \"forward\"}\n\n{\"t\": 0.6, "
      "\"work~r\":2{$t\": "
      "0.5, \"worker\": \"w1\", \"action\x18: \"forward\"}\n{\x04\x00\x00\x00 1.25, \"ction\": "
      "\"backward\"}\nnot json\n[1]\n{\"t\": 0.1e99, \"worker\": \"w2\", \"action\": \"left\"}\r\n"s);
  const auto leader = agg::make_aggregator("leader");
  std::ostringstream found_errors;
  const VoteLinesRead found_read = read_vote_lines(found, *leader, max_t_s, sink, found_errors);
  CHECK(found_read.lines == 7);
  CHECK(found_read.bad == 6);
  CHECK(found_errors.str().find("line 7: field 't' must be at most") != std::string::npos);
}

// mturk_response, corpus/mturk_response/regression-count-overflow: a count
// beyond an int ("NumberOfAssignmentsAvailable": 81e10) was converted to one,
// which is undefined behaviour (UBSan). It is a BadAnswer now.
TEST_CASE("an MTurk count beyond an int is a bad answer", "[fuzz][mturk]") {
  const nlohmann::json page = mturk::answer_object(
      "ListHITs",
      R"({"NumResults": 1, "HITs": [{"HmberOfasigsnmentsPending": 0, )"
      R"("NumberOfAssignmentsAvailable": 81e10, "NumberOfAssignmentsCompleted": 1}], )"
      R"("NextToken": "p2"})",
      "");
  try {
    mturk::hits_page(page);
    FAIL("a page with a count of 81e10 was read");
  } catch (const mturk::ApiError& e) {
    CHECK(e.type == "BadAnswer");
    CHECK(e.http_status == 200);
    CHECK(e.message == "unexpected answer: NumberOfAssignmentsAvailable is not a count");
  }
  for (const char* hit : {R"({"HIT": {"MaxAssignments": -2147483649}})",
                          R"({"HIT": {"NumberOfAssignmentsPending": "1e10"}})",
                          R"({"HIT": {"NumberOfAssignmentsCompleted": "nan"}})"}) {
    INFO(hit);
    CHECK_THROWS_AS(mturk::hit_answer("GetHIT", nlohmann::json::parse(hit)), mturk::ApiError);
  }
  const mturk::Hit edge = mturk::hit_answer(
      "GetHIT", nlohmann::json::parse(R"({"HIT": {"MaxAssignments": 2147483647, )"
                                      R"("NumberOfAssignmentsPending": -2147483648}})"));
  CHECK(edge.max_assignments == 2147483647);
  CHECK(edge.pending == -2147483648);
}

// config, corpus/config/regression-tls-key-alone: not a bug but the
// harness's: "server.tls_key=b=rk.endpointe.2" is taken (flags come one at a
// time) and validate() refuses the key without server.tls_cert, as it
// should. The harness now allows validate() to refuse a combination, never
// a run.* range, which every run.* key checks when it is set.
TEST_CASE("validate() refuses combinations that no single key can check", "[fuzz][config]") {
  Config c;
  set_config_value(c, "server.tls_key", "b=rk.endpointe.2");
  CHECK(c.server.tls_key == "b=rk.endpointe.2");
  try {
    validate(c);
  } catch (const ConfigError& e) {
    CHECK_FALSE(std::string_view(e.what()).starts_with("run."));
  }
  Config run;
  set_config_value(run, "run.window_s", "0.5");
  CHECK_NOTHROW(validate(run));
  CHECK_THROWS_AS(set_config_value(run, "run.window_s", "0"), ConfigError);
}
