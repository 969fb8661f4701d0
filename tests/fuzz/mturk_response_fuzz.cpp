// The MTurk client's reading of the API's answers (server/mturk/answer.hpp).
// The first byte picks the HTTP status (its value modulo 4: 0 200, 1 400,
// 2 500, 3 503; the seeds start with '0' or '1'), the rest is the body.
// A 200 answer's object is read by every typed view the client has (each
// operation's answer has its own shape, but any could arrive), an error
// answer by answer_error.
//
// Checked: ApiError is the only exception, and one from a view is
// "BadAnswer" at 200; an error answer always has a type and a message, keeps
// the status and drops the type's namespace; the amounts and times a view
// returns are finite (and UBSan checks the counts' conversion to int).
#include <array>
#include <cmath>
#include <cstdint>
#include <string>
#include <string_view>

#include "server/mturk/answer.hpp"
#include "tests/fuzz/check.hpp"

namespace mturk = crowddrone::server::mturk;

namespace {

// Runs one view; an ApiError must be a BadAnswer at 200.
template <class F>
void view(F&& f) {
  try {
    f();
  } catch (const mturk::ApiError& e) {
    FUZZ_CHECK(e.type == "BadAnswer" && e.http_status == 200, "a view's error is not BadAnswer");
    FUZZ_CHECK(std::string_view(e.what()).starts_with("MTurk "), "an error without its operation");
  }
}

void check_hit(const mturk::Hit& h) {
  FUZZ_CHECK(
      std::isfinite(h.reward_usd) && std::isfinite(h.created_at) && std::isfinite(h.expires_at),
      "a HIT with a number that is not finite");
}

void check_assignment(const mturk::Assignment& a) {
  FUZZ_CHECK(std::isfinite(a.accepted_at) && std::isfinite(a.submitted_at),
             "an assignment with a time that is not finite");
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  static constexpr std::array<int, 4> statuses = {200, 400, 500, 503};
  const int status = statuses[static_cast<std::uint8_t>(data[0] - '0') % statuses.size()];
  const std::string_view body(reinterpret_cast<const char*>(data) + 1, size - 1);

  if (status != 200) {
    const mturk::ApiError e = mturk::answer_error("GetHIT", status, body, "req-1");
    FUZZ_CHECK(!e.type.empty() && !e.message.empty(), "an error answer without type or message");
    FUZZ_CHECK(e.http_status == status, "an error answer with another status");
    FUZZ_CHECK(e.type.find('#') == std::string::npos, "an error type with its namespace");
    (void)e.token_already_used();
    return 0;
  }

  nlohmann::json a;
  try {
    a = mturk::answer_object("GetHIT", body, "req-1");
  } catch (const mturk::ApiError& e) {
    FUZZ_CHECK(e.type == "BadAnswer" && e.http_status == 200, "a bad 200 answer not BadAnswer");
    return 0;
  }
  FUZZ_CHECK(a.is_object(), "answer_object: not an object");
  view([&] { check_hit(mturk::hit_answer("GetHIT", a)); });
  view([&] {
    for (const mturk::Hit& h : mturk::hits_page(a).items) check_hit(h);
  });
  view([&] {
    for (const mturk::Assignment& x : mturk::assignments_page(a).items) check_assignment(x);
  });
  view([&] { (void)mturk::worker_blocks_page(a); });
  view([&] { (void)mturk::notify_failures(a); });
  view([&] {
    const mturk::Balance b = mturk::balance_answer(a);
    FUZZ_CHECK(std::isfinite(b.available_usd) && std::isfinite(b.on_hold_usd),
               "a balance that is not finite");
  });
  view([&] { (void)mturk::qualification_type_named(a, "crowddrone-participants"); });
  view([&] { (void)mturk::created_qualification_type(a); });
  return 0;
}
