// Metrics on synthetic logs whose answers are computed by hand.
#include <catch2/catch.hpp>

#include "sim/metrics.hpp"

using namespace crowddrone::sim;
using crowddrone::agg::Action;
using crowddrone::agg::Decision;

namespace {

Scenario square() {
  // A figure-of-eight-kind scenario whose optimal path is the square
  // (0,0) (4,0) (4,4) (0,4), closed.
  Scenario s;
  s.kind = "figure-of-eight";
  for (int i = 0; i < 4; ++i)
    s.rings.push_back({i + 1, {i == 1 || i == 2 ? 4.0 : 0.0, i >= 2 ? 4.0 : 0.0, 1.3}, 0});
  s.path = {0, 1, 2, 3};
  return s;
}

Sample at(double t, double x, double y, double yaw = 0) {
  Sample s;
  s.t_s = t;
  s.position_m = {x, y, 1.3};
  s.yaw_rad = yaw;
  return s;
}

}  // namespace

TEST_CASE("positional error is the time-weighted mean distance from the path", "[sim]") {
  RunLog log;
  // 1 m inside the bottom edge for 10 s, then on the edge for 10 s. Trapezoid:
  // samples at distance 1 (t = 0, 10) and 0 (t = 10.001, 20)... keep it exact:
  log.samples = {at(0, 2, 1), at(10, 2, 1), at(20, 2, 0), at(30, 2, 0)};
  // Intervals: [0,10] mean 1; [10,20] mean 0.5; [20,30] mean 0 -> (10 + 5 + 0) / 30 = 0.5.
  const Metrics m = compute_metrics(square(), 1.0, 30, log);
  REQUIRE(m.positional_error_m);
  CHECK(*m.positional_error_m == Approx(0.5));
  // The closing edge counts: (0.5, 2) is 0.5 m from the edge (0,4)-(0,0).
  log.samples = {at(0, 0.5, 2), at(1, 0.5, 2)};
  CHECK(*compute_metrics(square(), 1.0, 1, log).positional_error_m == Approx(0.5));
  // The blocked path has no positional error (its optimal path depends on the walls).
  Scenario dbp = square();
  dbp.kind = "dynamic-blocked-path";
  CHECK_FALSE(compute_metrics(dbp, 1.0, 1, log).positional_error_m);
}

TEST_CASE("stationary and inaction time follow the decisions and the hold rule", "[sim]") {
  RunLog log;
  // 60 s run, hold 1 s:
  //  t=10 forward       -> executed [10, 11): moving
  //  t=20 left (0,1)    -> [20, 20.5): linear 0, not inaction
  //  t=20.5 none (0,0)  -> [20.5, 21.5): stationary and inaction
  //  t=30 forward-left  -> [30, 31): moving
  // No decision in force for 60 - 1 - 0.5 - 1 - 1 = 56.5 s (stationary and inaction).
  log.decisions = {{10, {1, 0}}, {20, {0, 1}}, {20.5, {0, 0}}, {30, {1, 1}}};
  const Metrics m = compute_metrics(square(), 1.0, 60, log);
  CHECK(m.stationary_s_per_min == Approx(56.5 + 0.5 + 1.0));
  CHECK(m.inaction_s_per_min == Approx(56.5 + 1.0));
  CHECK(m.decisions == 4);
  // Over two minutes, per minute halves the total... of a run twice as long.
  const Metrics m2 = compute_metrics(square(), 1.0, 120, log);
  CHECK(m2.inaction_s_per_min == Approx((116.5 + 1.0) / 2));
}

TEST_CASE("input rate, rings, collisions and time to goal", "[sim]") {
  RunLog log;
  for (int i = 0; i < 90; ++i)
    log.votes.push_back({i * 1.0, static_cast<crowddrone::agg::MemberId>(i % 3), Action::forward});
  log.events = {{12, EventKind::ring_passed, 1, "{}"},
                {20, EventKind::ring_passed, 2, "{}"},
                {30, EventKind::collision, 1, "{}"},
                {36, EventKind::ring_passed, 3, "{}"},
                {80, EventKind::goal_reached, 0, "{}"}};
  const Metrics m = compute_metrics(square(), 1.0, 90, log);
  CHECK(m.votes == 90);
  CHECK(m.voters == 3);
  CHECK(m.input_rate_per_min == Approx(60.0));  // 90 votes in 1.5 min
  CHECK(*m.input_rate_per_member_per_min == Approx(20.0));
  CHECK(m.rings_passed == 3);
  CHECK(*m.time_between_rings_s == Approx(12.0));  // (36 - 12) / 2
  CHECK(m.rings_per_min == Approx(2.0));
  CHECK(m.collisions == 1);
  CHECK(m.goal_reached);
  CHECK(*m.time_to_goal_s == 80.0);
  const Metrics none = compute_metrics(square(), 1.0, 90, RunLog{});
  CHECK_FALSE(none.time_between_rings_s);
  CHECK_FALSE(none.input_rate_per_member_per_min);
  CHECK(none.inaction_s_per_min == Approx(60.0));
}

TEST_CASE("reaction time: from a wall appearing until the heading has turned 20 degrees", "[sim]") {
  RunLog log;
  // Heading 0 until t = 5.0, then turning at 0.5 rad/s: 20 degrees (0.349 rad)
  // is reached at 5.698 s; samples every 0.1 s -> first at 5.7 s, 1.7 s after the wall.
  for (int i = 0; i <= 100; ++i) {
    const double t = i * 0.1;
    log.samples.push_back(at(t, 0, 0, t <= 5.0 ? 0.0 : 0.5 * (t - 5.0)));
  }
  log.events = {{4.0, EventKind::wall_spawned, 0, "{}"},
                // A second wall at 9.5: the heading there is 2.25 rad and turns only
                // 0.25 rad more before the log ends.
                {9.5, EventKind::wall_spawned, 1, "{}"}};
  Scenario dbp = square();
  dbp.kind = "dynamic-blocked-path";
  const Metrics m = compute_metrics(dbp, 1.0, 10, log);
  CHECK(m.walls_spawned == 2);
  CHECK(m.walls_reacted == 1);
  REQUIRE(m.reaction_time_s);
  CHECK(*m.reaction_time_s == Approx(1.7).margin(1e-9));
  // Wrapping: a heading from 3.1 to -3.1 is a turn of 0.08 rad, not 6.2.
  log.samples = {at(0, 0, 0, 3.1), at(1, 0, 0, -3.1), at(2, 0, 0, -2.7)};
  log.events = {{0, EventKind::wall_spawned, 0, "{}"}};
  CHECK(*compute_metrics(dbp, 1.0, 2, log).reaction_time_s == Approx(2.0));
}
