// The live control loop without sockets: who holds a member, the rate limit
// across sessions, pruning of departed members, the pose for the camera.
#include <catch2/catch.hpp>
#include <chrono>
#include <thread>

#include "server/live/live_run.hpp"
#include "sim/scenario.hpp"
#include "tests/support/eventually.hpp"

using namespace crowddrone;
using namespace crowddrone::server;
using namespace std::chrono_literals;

namespace {
const sim::Scenario& figure_of_eight() {
  static const sim::Scenario s = sim::find_scenario("figure-of-eight", CROWDDRONE_CONFIG_DIR);
  return s;
}
using crowddrone::test::eventually;
}  // namespace

TEST_CASE("only a member's newest session ends it", "[live]") {
  LiveRun run(Config{}, figure_of_eight(), nullptr);
  LiveRun::Lease first = run.join("W1");
  LiveRun::Lease second = run.join("W1");  // the page reconnected; the old socket lingers
  REQUIRE(first.member() == second.member());
  CHECK(run.stats().humans_connected == 1);
  first.release();  // the dead socket times out at last
  CHECK(run.vote(second.member(), agg::Action::forward) == VoteResult::accepted);
  CHECK(run.stats().humans_connected == 1);
  second.release();
  CHECK(run.vote(second.member(), agg::Action::forward) == VoteResult::not_joined);
  CHECK(run.stats().humans_connected == 0);
  LiveRun::Lease back = run.join("W1");  // same worker, same member
  CHECK(back.member() == second.member());
}

TEST_CASE("a second join does not refill the rate limit", "[live]") {
  Config c;
  c.limits.votes_per_s = 1;
  c.limits.vote_burst = 10;
  LiveRun run(c, figure_of_eight(), nullptr);
  LiveRun::Lease a = run.join("W1");
  int accepted = 0;
  for (int i = 0; i < 10; ++i)
    accepted += run.vote(a.member(), agg::Action::left) == VoteResult::accepted ? 1 : 0;
  CHECK(accepted == 10);
  LiveRun::Lease b = run.join("W1");
  int more = 0;
  for (int i = 0; i < 10; ++i)
    more += run.vote(b.member(), agg::Action::left) == VoteResult::accepted ? 1 : 0;
  CHECK(more <= 1);  // one token may have come back at 1/s meanwhile
}

TEST_CASE("members gone longer than the window are pruned", "[live]") {
  Config c;
  c.run.params.window_s = 0.1;
  LiveRun run(c, figure_of_eight(), nullptr);
  LiveRun::Lease stays = run.join("W-stays");
  for (int i = 0; i < 20000; ++i) {
    LiveRun::Lease visitor = run.join("");  // anonymous: joins and leaves at once
  }
  LiveRun::Lease named = run.join("W-returns");
  const agg::MemberId returns = named.member();
  named.release();
  CHECK(run.stats().members_tracked >= 2);
  // The 10 Hz publish prunes departures older than the window.
  CHECK(eventually([&] { return run.stats().members_tracked == 1; }));
  CHECK(run.stats().humans_connected == 1);
  CHECK(run.vote(stays.member(), agg::Action::forward) == VoteResult::accepted);
  // A pruned named worker comes back as the same member.
  LiveRun::Lease again = run.join("W-returns");
  CHECK(again.member() == returns);
}

TEST_CASE("the pose is published every step, the state at 10 Hz", "[live]") {
  Config c;
  c.run.bots = "optimal:3";
  LiveRun run(c, figure_of_eight(), nullptr);
  REQUIRE(eventually([&] { return run.pose().t_s > 0.5; }));
  // Within one state period the pose moves on many times.
  const double state_t = run.state()->shared.t_s;
  std::vector<double> seen;
  for (int i = 0; i < 20 && run.state()->shared.t_s == state_t; ++i) {
    seen.push_back(run.pose().t_s);
    std::this_thread::sleep_for(2ms);
  }
  std::sort(seen.begin(), seen.end());
  seen.erase(std::unique(seen.begin(), seen.end()), seen.end());
  CHECK(seen.size() >= 3);
}

TEST_CASE("after the run ends, leases end quietly and votes are refused", "[live]") {
  LiveRun run(Config{}, figure_of_eight(), nullptr);
  LiveRun::Lease a = run.join("W1");
  run.stop();
  CHECK(run.vote(a.member(), agg::Action::forward) == VoteResult::finished);
  a.release();  // no crash, no effect
  CHECK(run.stats().humans_connected == 1);
}

TEST_CASE("vote to frame: a vote is measured at the first frame of a step that counted it",
          "[live][video]") {
  LiveRun run(Config{}, figure_of_eight(), nullptr);
  LiveRun::Lease a = run.join("W1");
  REQUIRE(eventually([&] { return run.pose().step > 10; }));  // the loop is stepping
  const std::uint64_t before = run.pose().step;
  REQUIRE(run.vote(a.member(), agg::Action::forward) == VoteResult::accepted);
  // The loop counts the vote at its next step (<= 1 ms).
  REQUIRE(eventually([&] { return run.pose().step > before + 1; }));
  // A frame of a pose from before the vote shows nothing of it.
  run.frame_encoded(before, std::chrono::steady_clock::now());
  CHECK(run.stats().frame_samples == 0);
  std::this_thread::sleep_for(20ms);
  run.frame_encoded(run.pose().step, std::chrono::steady_clock::now());
  const LiveRun::Stats s = run.stats();
  CHECK(s.frame_samples == 1);
  CHECK(s.frame_p50_ms >= 20);              // it waited at least the 20 ms before that frame
  CHECK(s.frame_p50_ms < 400);              // not the overflow bin (0.5 s and more reads 500)
  CHECK(s.frame_p99_ms == s.frame_p50_ms);  // one sample: every percentile is its bin
  // Once measured, never again.
  run.frame_encoded(run.pose().step, std::chrono::steady_clock::now());
  CHECK(run.stats().frame_samples == 1);
  // A vote nobody saw (no frame drawn for its step) gives no sample.
  const std::uint64_t now = run.pose().step;
  REQUIRE(run.vote(a.member(), agg::Action::left) == VoteResult::accepted);
  REQUIRE(eventually([&] { return run.pose().step > now + 1; }));
  run.frame_skipped(run.pose().step);
  run.frame_encoded(run.pose().step, std::chrono::steady_clock::now());
  CHECK(run.stats().frame_samples == 1);
}
