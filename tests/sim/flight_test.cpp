// Whole flights: optimal crowds fly the scenarios; every aggregator and mix
// runs deterministically.
#include <catch2/catch.hpp>

#include "sim/simulation.hpp"

using namespace crowddrone::sim;

namespace {
const std::filesystem::path config = CROWDDRONE_CONFIG_DIR;
}

TEST_CASE("five optimal members under Borda pass 20 rings in 5 minutes within 1 m of the path",
          "[sim][flight]") {
  const Scenario s = find_scenario("figure-of-eight", config);
  SimulationSpec spec;
  spec.aggregator = "borda";
  spec.crowd = parse_crowd("optimal:5");
  spec.duration_s = 300;
  const SimulationResult r = simulate(s, spec);
  INFO(to_json(r.metrics));
  CHECK(r.metrics.rings_passed >= 20);
  REQUIRE(r.metrics.positional_error_m);
  CHECK(*r.metrics.positional_error_m < 1.0);
  // Rings are passed in path order: ids follow the path, wrapping around.
  std::vector<int> ids;
  for (const Event& e : r.log.events)
    if (e.kind == EventKind::ring_passed) ids.push_back(e.index);
  const std::vector<int> order = {2, 3, 4, 5, 6, 7, 1, 8, 9, 10, 11, 12, 13, 1};
  for (std::size_t i = 0; i < ids.size(); ++i) CHECK(ids[i] == order[i % order.size()]);
}

TEST_CASE("optimal members reach the DBP goal under every aggregator", "[sim][flight]") {
  const Scenario s = find_scenario("dynamic-blocked-path", config);
  for (const char* a : {"mob", "leader", "majority", "borda", "weighted-borda", "kemeny"}) {
    SimulationSpec spec;
    spec.aggregator = a;
    spec.crowd = parse_crowd("optimal:5");
    spec.duration_s = 300;
    const SimulationResult r = simulate(s, spec);
    INFO(a << ": " << to_json(r.metrics));
    CHECK(r.finished);
    CHECK(r.metrics.goal_reached);
    CHECK(r.metrics.walls_spawned == 5);
    CHECK(r.metrics.walls_reacted == 5);
    CHECK(r.log.samples.back().position_m.x >= 38.5);
  }
}

TEST_CASE("every aggregator and crowd mix runs both scenarios deterministically", "[sim][flight]") {
  for (const char* scenario : {"figure-of-eight", "dynamic-blocked-path"}) {
    const Scenario s = find_scenario(scenario, config);
    for (const char* a : {"mob", "leader", "majority", "borda", "weighted-borda", "kemeny"}) {
      for (const char* mix : {"optimal:3,random:1,malicious:1,idle:1", "random:4", "idle:3"}) {
        SimulationSpec spec;
        spec.aggregator = a;
        spec.crowd = parse_crowd(mix);
        spec.duration_s = 20;
        spec.arena.seed = 3;
        const SimulationResult one = simulate(s, spec), two = simulate(s, spec);
        INFO(scenario << " " << a << " " << mix);
        CHECK(to_json(one.metrics) == to_json(two.metrics));
        CHECK(one.log.samples.size() == two.log.samples.size());
        if (std::string(mix) == "idle:3")
          CHECK(one.metrics.votes == 0);
        else
          CHECK(one.metrics.votes > 0);
        // The drone stays inside the walls whatever the crowd does.
        for (const Sample& x : one.log.samples) {
          REQUIRE(s.interior.contains(x.position_m.xy()));
          REQUIRE(x.position_m.z < s.wall_height_m);
        }
      }
    }
  }
}
