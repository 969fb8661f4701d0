// The arena: determinism, the hold rule, time stamps, rings, walls and the goal.
#include <catch2/catch.hpp>
#include <cstring>

#include "sim/arena.hpp"
#include "sim/simulation.hpp"

using namespace crowddrone;
using namespace crowddrone::sim;

namespace {

const std::filesystem::path config = CROWDDRONE_CONFIG_DIR;

bool identical(const std::vector<Sample>& a, const std::vector<Sample>& b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i) {
    const double x[] = {a[i].t_s,     a[i].position_m.x,   a[i].position_m.y,  a[i].position_m.z,
                        a[i].yaw_rad, a[i].velocity_mps.x, a[i].velocity_mps.y};
    const double y[] = {b[i].t_s,     b[i].position_m.x,   b[i].position_m.y,  b[i].position_m.z,
                        b[i].yaw_rad, b[i].velocity_mps.x, b[i].velocity_mps.y};
    if (std::memcmp(x, y, sizeof x) != 0) return false;
  }
  return true;
}

// Steps the arena until time t, voting `a` for member 0 every `every` seconds from `from`.
void fly_until(Arena& arena, double t, std::optional<agg::Action> a = std::nullopt, double from = 0,
               double every = 0.5) {
  double next = from;
  while (arena.time_s() < t - 1e-9) {
    if (a && arena.time_s() >= next - 1e-9) {
      arena.submit_vote(0, *a);
      next += every;
    }
    arena.step();
  }
}

// A scenario whose drone starts `before` metres ahead of path ring `k`, on its
// normal, shifted `aside` metres sideways, hovering; the path is cut to rings
// 1, 2, 3 so that the drone starts towards ring k.
Scenario facing_ring(std::size_t k, double before, double aside) {
  Scenario s = find_scenario("figure-of-eight", config);
  s.path = {0, 1, 2};
  const Ring& r = s.rings[static_cast<std::size_t>(s.path[k])];
  const Vec2 n = r.normal();
  const Vec2 side{-n.y, n.x};
  s.start = r.centre.xy() - before * n + aside * side;
  s.start_yaw_rad = std::atan2(n.y, n.x);
  s.start_on_ground = false;
  return s;
}

}  // namespace

TEST_CASE("same scenario, seed and votes give a bit-identical trajectory", "[sim]") {
  for (const char* name : {"figure-of-eight", "dynamic-blocked-path"}) {
    const Scenario s = find_scenario(name, config);
    SimulationSpec spec;
    spec.aggregator = "majority";
    spec.crowd = parse_crowd("optimal:3,random:2,malicious:1");
    spec.duration_s = 60;
    spec.arena.seed = 7;
    const SimulationResult a = simulate(s, spec);
    const SimulationResult b = simulate(s, spec);
    INFO(name);
    CHECK(a.log.samples.size() >= 60 * 20);  // at least 20 Hz
    CHECK(identical(a.log.samples, b.log.samples));
    CHECK(a.log.events.size() == b.log.events.size());
    CHECK(to_json(a.metrics) == to_json(b.metrics));
    spec.arena.seed = 8;  // another seed: other bot timings, another trajectory
    CHECK_FALSE(identical(a.log.samples, simulate(s, spec).log.samples));
  }
}

TEST_CASE("a decision is executed until hold passes, then the drone stops", "[sim]") {
  const Scenario s = find_scenario("figure-of-eight", config);
  RunLog log;
  Arena arena(s, agg::make_aggregator("mob"), ArenaConfig{}, &log);
  fly_until(arena, 3.0);  // take off
  CHECK_FALSE(arena.executing());
  CHECK(arena.drone().position_m.z == Approx(1.3).margin(0.05));
  arena.submit_vote(0, agg::Action::forward);
  arena.step();
  REQUIRE(log.votes.size() == 1);
  CHECK(log.votes[0].t_s == Approx(3.0));  // stamped with the step's run time
  REQUIRE(log.decisions.size() == 1);
  CHECK(log.decisions[0].t_s == log.votes[0].t_s);
  CHECK(arena.executing() == agg::Decision{1, 0});
  const Vec2 start = arena.drone().position_m.xy();
  fly_until(arena, 3.999);
  CHECK(arena.executing() == agg::Decision{1, 0});
  fly_until(arena, 4.01);
  CHECK_FALSE(arena.executing());  // hold (1 s) has passed
  fly_until(arena, 8.0);
  CHECK(std::abs(arena.drone().forward_speed_mps()) < 0.05);  // braked to a stop
  const double moved = norm(arena.drone().position_m.xy() - start);
  CHECK(moved > 0.4);  // it flew forward for a second at up to 1 m/s
  CHECK(moved < 1.2);
}

TEST_CASE("flying through the next ring's disc passes it, beside it does not", "[sim]") {
  {
    const Scenario s = facing_ring(1, 1.2, 0.0);  // ring 2, the second on the path
    RunLog log;
    Arena arena(s, agg::make_aggregator("mob"), ArenaConfig{}, &log);
    REQUIRE(arena.progress().next_ring == 1);
    fly_until(arena, 3.5, agg::Action::forward, 0.5);  // 2.5 s at up to 1 m/s
    REQUIRE(arena.progress().rings_passed == 1);
    CHECK(arena.progress().next_ring == 2);
    REQUIRE(log.events.size() == 1);
    CHECK(log.events[0].kind == EventKind::ring_passed);
    CHECK(log.events[0].index == 2);  // the ring's id
  }
  {
    const Scenario s = facing_ring(1, 1.2, 1.0);  // 1 m beside the centre: outside 0.75 m
    Arena arena(s, agg::make_aggregator("mob"), ArenaConfig{});
    fly_until(arena, 3.5, agg::Action::forward, 0.5);
    CHECK(arena.progress().rings_passed == 0);
    CHECK(arena.progress().next_ring == 1);
  }
  {
    // From the far side counts too ("in either direction"): a path of rings 2
    // and 3 only, the drone 2 m beyond ring 2 and facing it.
    Scenario s = facing_ring(1, -2.0, 0.0);
    s.start_yaw_rad += std::numbers::pi;
    s.path = {1, 2};
    Arena arena(s, agg::make_aggregator("mob"), ArenaConfig{});
    REQUIRE(arena.progress().next_ring == 0);  // ring 2
    fly_until(arena, 6.0, agg::Action::forward, 0.5);
    CHECK(arena.progress().rings_passed == 1);
  }
}

TEST_CASE("a DBP wall appears when the drone enters the trigger band and stops it", "[sim]") {
  const Scenario s = find_scenario("dynamic-blocked-path", config);
  RunLog log;
  Arena arena(s, agg::make_aggregator("mob"), ArenaConfig{}, &log);
  double max_x = -1e9;
  double next = 2.0;
  while (arena.time_s() < 25.0) {
    if (arena.time_s() >= next) {
      arena.submit_vote(0, agg::Action::forward);
      next += 0.5;
    }
    arena.step();
    max_x = std::max(max_x, arena.drone().position_m.x);
  }
  REQUIRE(arena.progress().walls.size() == 3);
  const Event* spawned = nullptr;
  for (const Event& e : log.events)
    if (e.kind == EventKind::wall_spawned) spawned = &e;
  REQUIRE(spawned != nullptr);
  CHECK(spawned->index == 0);
  // It appeared as the drone entered x >= 6, 2.2 m before the wall's face at 8.2.
  auto it = std::lower_bound(log.samples.begin(), log.samples.end(), spawned->t_s,
                             [](const Sample& a, double t) { return a.t_s < t; });
  REQUIRE(it != log.samples.end());
  CHECK(it->position_m.x == Approx(6.0).margin(0.05));
  // Sections at y = -3 and 3 cover the corridor's middle: the drone is stopped.
  CHECK(max_x < 8.2 - 0.2);
  CHECK(arena.progress().collisions >= 1);
  CHECK(arena.progress().fired[0]);
  CHECK_FALSE(arena.progress().fired[1]);
}

TEST_CASE("reaching the goal region ends a DBP run", "[sim]") {
  Scenario s = find_scenario("dynamic-blocked-path", config);
  s.start = {37.5, 0.0};  // past the last trigger band
  s.start_on_ground = false;
  RunLog log;
  Arena arena(s, agg::make_aggregator("mob"), ArenaConfig{}, &log);
  fly_until(arena, 0.0);
  double t = 0;
  while (!arena.finished() && arena.time_s() < 10) {
    if (arena.time_s() >= t) {
      arena.submit_vote(0, agg::Action::forward);
      t += 0.5;
    }
    arena.step();
  }
  CHECK(arena.finished());
  CHECK(arena.drone().position_m.x >= 38.5);
  REQUIRE_FALSE(log.events.empty());
  CHECK(log.events.back().kind == EventKind::goal_reached);
  CHECK(arena.progress().walls.empty());
}
