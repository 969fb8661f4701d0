// Scenario files: the shipped ones load; broken ones name the file and the field.
#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "sim/scenario.hpp"

using namespace crowddrone::sim;
namespace fs = std::filesystem;

namespace {

const fs::path config = CROWDDRONE_CONFIG_DIR;

// Writes `j` to a temporary file and returns the loader's error message ("" if it loaded).
std::string load_error(const std::string& text) {
  const fs::path file = fs::temp_directory_path() / "crowddrone-scenario-test.json";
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
  CHECK(s.kind == ScenarioKind::figure_of_eight);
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
  CHECK(s.kind == ScenarioKind::dynamic_blocked_path);
  REQUIRE(s.triggers.size() == 5);
  CHECK(s.triggers[0].x0_m == 6.0);
  CHECK(s.triggers[4].spawn_x_m == 37.0);
  CHECK(s.goal_region.contains({40, 0}));
  auto ys = [&](double drone_y, int coin) {
    std::vector<double> out;
    for (const Box& b : s.wall_sections(s.triggers[0], drone_y, coin)) {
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
  CHECK_THAT(load_error(j.dump()), Catch::Contains("crowddrone-scenario-test.json") &&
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
