// Scenario files: the shipped ones load; broken ones name the file and the field.
#include <algorithm>
#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "sim/arena.hpp"
#include "sim/kinds/dynamic_blocked_path.hpp"
#include "sim/metrics.hpp"
#include "sim/scenario.hpp"
#include "sim/scenario_rules.hpp"
#include "tests/support/scratch.hpp"

using namespace crowddrone::sim;
namespace fs = std::filesystem;

namespace {

const fs::path config = CROWDDRONE_CONFIG_DIR;

// Writes `j` to a temporary file and returns the loader's error message ("" if it loaded).
std::string load_error(const std::string& text) {
  const fs::path file = crowddrone::test::scratch_file("scenario-test.json");
  { std::ofstream(file) << text; }
  try {
    load_scenario(file);
    return "";
  } catch (const ScenarioError& e) {
    return e.what();
  }
}

nlohmann::json shipped(const char* name) {
  std::ifstream in(config / "scenarios" / (std::string(name) + ".json"));
  return nlohmann::json::parse(in);
}

}  // namespace

TEST_CASE("the figure of eight loads with its 13 rings and closed path", "[sim]") {
  const Scenario s = find_scenario("figure-of-eight", config);
  CHECK(s.rules().kind() == "figure-of-eight");
  CHECK(s.rings.size() == 13);
  CHECK(s.path.size() == 14);
  CHECK(s.rings[static_cast<std::size_t>(s.path[7])].id == 1);  // the shared middle ring
  CHECK(s.ring_radius_m == 0.75);
  CHECK(s.altitude_m == 1.3);
  CHECK(s.interior.x0 == -9.0);
  CHECK(s.interior.y1 == 5.0);
  // About 3.47 m between consecutive rings on the path (paper_figures.spacing_m).
  const auto pts = s.optimal_path();
  for (std::size_t i = 0; i < pts.size(); ++i)
    CHECK(norm(pts[(i + 1) % pts.size()] - pts[i]) == Approx(3.47).margin(0.02));
  const auto walls = s.boundary_walls(0.5);
  REQUIRE(walls.size() == 4);
  CHECK(walls[0].centre.x + walls[0].size.x / 2 == Approx(-9.0));  // -x wall's inner face
}

TEST_CASE("the dynamic blocked path loads with five triggers and the section rule", "[sim]") {
  const Scenario s = find_scenario("dynamic-blocked-path", config);
  CHECK(s.rules().kind() == "dynamic-blocked-path");
  REQUIRE(s.triggers.size() == 5);
  CHECK(s.triggers[0].x0_m == 6.0);
  CHECK(s.triggers[4].spawn_x_m == 37.0);
  CHECK(s.goal_region.contains({40, 0}));
  auto ys = [&](double drone_y, int coin) {
    std::vector<double> out;
    for (const Box& b : wall_sections(s, s.triggers[0], drone_y, coin)) {
      CHECK(b.centre.x == 9.0);
      CHECK(b.size.y == 7.6);
      out.push_back(b.centre.y);
    }
    return out;
  };
  CHECK(ys(5.0, 0) == std::vector<double>{3, 9, -9});
  CHECK(ys(5.0, 1) == std::vector<double>{3, 9, -3});
  CHECK(ys(0.0, 0) == std::vector<double>{-3, 3, -9});
  CHECK(ys(0.0, 1) == std::vector<double>{-3, 3, 9});
  CHECK(ys(-3.0, 1) == std::vector<double>{-3, 3, 9});  // -3 <= y < 3
  CHECK(ys(-5.0, 0) == std::vector<double>{-9, -3, 3});
  CHECK(ys(-5.0, 1) == std::vector<double>{-9, -3, 9});
}

TEST_CASE("a missing or malformed scenario file names the file and the field", "[sim]") {
  CHECK_THROWS_WITH(find_scenario("no-such-scenario", config),
                    Catch::Contains("no-such-scenario.json") && Catch::Contains("cannot open"));
  CHECK_THAT(load_error("{ not json"), Catch::Contains("not valid JSON"));
  CHECK_THAT(load_error("[]"), Catch::Contains("expected a JSON object"));

  nlohmann::json j = shipped("figure-of-eight");
  j["rings"][3].erase("yaw");
  CHECK_THAT(load_error(j.dump()), Catch::Contains("scenario-test.json") &&
                                       Catch::Contains("field 'rings[3].yaw': missing"));
  j = shipped("figure-of-eight");
  j["rings"][0]["x"] = "left";
  CHECK_THAT(load_error(j.dump()), Catch::Contains("field 'rings[0].x': expected a number"));
  j = shipped("figure-of-eight");
  j["path"][2] = 99;
  CHECK_THAT(load_error(j.dump()), Catch::Contains("field 'path[2]': no ring has id 99"));
  j = shipped("figure-of-eight");
  j["room"]["interior"]["x"] = {9.0, -9.0};
  CHECK_THAT(load_error(j.dump()), Catch::Contains("field 'room.interior.x': expected low < high"));
  j = shipped("figure-of-eight");
  j["kind"] = "maze";
  CHECK_THAT(load_error(j.dump()), Catch::Contains("field 'kind'"));
  j = shipped("figure-of-eight");
  j["flight_altitude"] = 5.0;
  CHECK_THAT(load_error(j.dump()), Catch::Contains("field 'flight_altitude'"));

  j = shipped("dynamic-blocked-path");
  j["triggers"][1].erase("spawn_x");
  CHECK_THAT(load_error(j.dump()), Catch::Contains("field 'triggers[1].spawn_x': missing"));
  j = shipped("dynamic-blocked-path");
  j["wall_sections"]["centres_y"] = {-9, 3, -3, 9};
  CHECK_THAT(load_error(j.dump()),
             Catch::Contains("field 'wall_sections.centres_y': expected increasing"));
  j = shipped("dynamic-blocked-path");
  j["drone_start"]["x"] = 100.0;
  CHECK_THAT(load_error(j.dump()), Catch::Contains("field 'drone_start': outside the interior"));
  // Unchanged files load.
  CHECK(load_error(shipped("dynamic-blocked-path").dump()).empty());
}

TEST_CASE("each kind's rules are registered under the name its file and JSON use", "[sim]") {
  // One file per kind: sim/kinds/NAME.cpp registers the kind NAME (with dashes).
  std::vector<std::string> files;
  for (const auto& e : fs::directory_iterator(config.parent_path() / "sim" / "kinds"))
    if (e.path().extension() == ".cpp") files.push_back(e.path().stem().string());
  std::sort(files.begin(), files.end());
  REQUIRE(scenario_kinds().size() == files.size());
  for (std::size_t i = 0; i < files.size(); ++i) {
    std::string dashed = files[i];
    std::replace(dashed.begin(), dashed.end(), '_', '-');
    CHECK(scenario_kinds()[i]->kind() == dashed);
    CHECK(&rules_for(dashed) == scenario_kinds()[i]);
  }
  // Every shipped scenario names a registered kind.
  for (const std::string& name : scenario_names(config)) {
    INFO(name);
    CHECK_NOTHROW(find_scenario(name, config).rules());
  }
  CHECK_THROWS_WITH(rules_for("maze"), Catch::Contains("unknown scenario kind 'maze'") &&
                                           Catch::Contains("figure-of-eight") &&
                                           Catch::Contains("dynamic-blocked-path"));
  Scenario kindless;
  CHECK_THROWS_AS(kindless.rules(), ScenarioError);
}

TEST_CASE("the rules say what each kind means: targets, progress, metrics, completion, drawing",
          "[sim]") {
  const Scenario foe = find_scenario("figure-of-eight", config);
  const Scenario dbp = find_scenario("dynamic-blocked-path", config);
  Progress fp, dp;
  foe.rules().start(foe, fp);
  dbp.rules().start(dbp, dp);

  // Progress for the live state message: the ring ahead of the start is ring 2.
  CHECK(next_ring_id(foe, fp) == 2);
  CHECK_FALSE(next_ring_id(dbp, dp));
  CHECK(dp.fired.size() == 5);
  dp.fired[0] = dp.fired[2] = true;
  const ProgressSummary sum = summarize(dbp, dp);
  CHECK(sum.walls_spawned == 2);
  CHECK_FALSE(sum.next_ring_id);
  CHECK_FALSE(sum.finished);
  dp.goal_reached = true;
  CHECK(summarize(dbp, dp).finished);
  CHECK_FALSE(foe.rules().finished(foe, fp));  // a figure of eight runs until its time is up
  CHECK(foe.rules().distance_to_target_m(foe, fp, {-1.505, -3.125}) == Approx(0));
  CHECK(dbp.rules().distance_to_target_m(dbp, dp, {37.0, 4.0}) == Approx(5.0));

  // Optimal paths: the closed loop of ring centres; start to goal.
  CHECK(foe.optimal_path().size() == 14);
  CHECK(foe.optimal_path_closed());
  CHECK(dbp.optimal_path() == std::vector<Vec2>{{0, 0}, {40, 0}});
  CHECK_FALSE(dbp.optimal_path_closed());

  // Which kind metrics apply; every one applies somewhere.
  CHECK(foe.rules().metric_applies("positional_error_m"));
  CHECK(foe.rules().metric_applies("time_between_rings_s"));
  CHECK_FALSE(foe.rules().metric_applies("reaction_time_s"));
  CHECK(dbp.rules().metric_applies("reaction_time_s"));
  CHECK_FALSE(dbp.rules().metric_applies("positional_error_m"));
  for (std::string_view key : kind_metric_keys) {
    bool somewhere = false;
    for (const ScenarioRules* k : scenario_kinds()) somewhere = somewhere || k->metric_applies(key);
    CHECK(somewhere);
  }

  // Completion as the report shows it.
  std::vector<Metrics> runs(3);
  runs[0].rings_passed = 4;
  runs[2].rings_passed = 5;
  runs[1].goal_reached = true;
  CHECK(foe.rules().completion(runs) == "9 rings");
  CHECK_FALSE(foe.rules().completion_share(runs));
  CHECK(dbp.rules().completion(runs) == "1/3");
  CHECK(*dbp.rules().completion_share(runs) == Approx(1.0 / 3));
  CHECK(foe.rules().map_px_per_m() == 40);
  CHECK(dbp.rules().map_px_per_m() == 20);

  // What the camera and the map draw: 13 rings, the next one lit; a labelled
  // goal, the trigger bands on the map only, and a goal post.
  SceneItems items;
  foe.rules().scene(foe, fp, items);
  REQUIRE(items.hoops.size() == 13);
  int lit = 0;
  for (const SceneItems::Hoop& h : items.hoops) {
    if (!h.lit) continue;
    ++lit;
    CHECK(h.label == 2);
  }
  CHECK(lit == 1);
  CHECK(items.areas.empty());
  items = {};
  dbp.rules().scene(dbp, dp, items);
  CHECK(items.hoops.empty());
  REQUIRE(items.areas.size() == 6);
  CHECK(std::count_if(items.areas.begin(), items.areas.end(),
                      [](const SceneItems::Area& a) { return !a.on_camera; }) == 5);
  CHECK(items.areas.back().label == "goal");
  CHECK(items.posts.size() == 1);
}

TEST_CASE("the walls of a stored trail are the arena's walls", "[sim]") {
  // walls_along replays the kind's own step rule with the arena's coin.
  const Scenario s = find_scenario("dynamic-blocked-path", config);
  std::vector<Vec2> trail;
  for (double x = 0; x <= 24; x += 0.02) trail.push_back({x, 0.5});
  const std::vector<Box> walls = walls_along(s, trail, 4);
  REQUIRE(walls.size() == 9);  // three triggers fired, three sections each
  CHECK(walls[0].centre.x == 9.0);
  CHECK(walls[8].centre.x == 23.0);
  CHECK(walls_along(find_scenario("figure-of-eight", config), trail, 4).empty());
}
