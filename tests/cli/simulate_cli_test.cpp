// `crowddrone simulate` through the real binary.
#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "tests/support/run_binary.hpp"
#include "tests/support/scratch.hpp"

namespace fs = std::filesystem;

TEST_CASE("simulate prints the metrics as JSON and a summary line", "[cli]") {
  const fs::path dir = crowddrone::test::scratch_dir("simulate-test");
  const std::string out = (dir / "metrics.json").string(), csv = (dir / "trajectory.csv").string();
  const auto r = run_binary(
      "simulate --scenario figure-of-eight --aggregator majority --crowd "
      "optimal:4,random:1 --duration 1m --seed 3 --out " +
      out + " --trajectory " + csv);
  REQUIRE(r.status == 0);
  const auto metrics = nlohmann::json::parse(r.out);
  CHECK(metrics["duration_s"] == 60.0);
  CHECK(metrics["voters"] == 5);
  CHECK(metrics["positional_error_m"].is_number());
  CHECK(metrics["reaction_time_s"].is_null());
  CHECK_THAT(r.err, Catch::Contains("simulate: figure-of-eight, majority, optimal:4,random:1, "
                                    "seed 3: 60.0 s simulated"));
  std::ifstream f(out);
  CHECK(nlohmann::json::parse(f) == metrics);
  std::ifstream t(csv);
  std::string header, line;
  std::getline(t, header);
  CHECK(header == "t,x,y,z,yaw,vx,vy,vz,yaw_rate,linear,angular,executing");
  int rows = 0;
  while (std::getline(t, line)) ++rows;
  CHECK(rows == 60 * 50 + 1);  // 50 Hz and the sample at t = 0
  // The same seed prints the same metrics.
  const auto again = run_binary(
      "simulate --scenario figure-of-eight --aggregator majority "
      "--crowd optimal:4,random:1 --duration 60 --seed 3");
  CHECK(again.out == r.out);
  fs::remove_all(dir);
}

TEST_CASE("simulate ends a DBP run at the goal", "[cli]") {
  const auto r = run_binary(
      "simulate --scenario dynamic-blocked-path --aggregator borda --crowd optimal:5 "
      "--duration 5m");
  REQUIRE(r.status == 0);
  const auto m = nlohmann::json::parse(r.out);
  CHECK(m["goal_reached"] == true);
  CHECK(m["duration_s"].get<double>() < 300);
  CHECK(m["time_to_goal_s"] == m["duration_s"]);
  CHECK_THAT(r.err, Catch::Contains("goal reached"));
}

TEST_CASE("simulate: bad options and files are clear errors", "[cli]") {
  auto bad = [](const std::string& args, const std::string& message, int status = 2) {
    const auto r = run_binary("simulate " + args);
    INFO(args << " -> " << r.err);
    CHECK(r.status == status);
    CHECK_THAT(r.err, Catch::Contains(message));
    CHECK(r.out.empty());
  };
  bad("--scenario figure-of-eight --crowd optimal:x", "bad count 'x'");
  bad("--scenario figure-of-eight --crowd pilots:3", "unknown crowd member kind 'pilots'");
  bad("--scenario figure-of-eight --duration soon", "bad duration 'soon'");
  bad("--scenario figure-of-eight --duration -5m", "bad duration");
  bad("--scenario figure-of-eight --aggregator copeland", "valid: mob, leader");
  bad("--scenario figure-of-eight --seed 1.5", "--seed");
  bad("--crowd optimal:1", "'--scenario' is required");
  bad("--scenario nowhere", "nowhere.json: cannot open the scenario file", 1);
  const fs::path broken = crowddrone::test::scratch_file("broken-scenario.json");
  { std::ofstream(broken) << R"({"name": "x", "kind": "figure-of-eight"})"; }
  bad("--scenario " + broken.string(), "field 'drone_start': missing", 1);
  fs::remove(broken);
}

TEST_CASE("simulate checks the run's parameters with the configuration's ranges", "[cli]") {
  const BinaryResult r = run_binary("simulate --scenario figure-of-eight --hold 0", "");
  CHECK(r.status == 2);
  CHECK_THAT(r.err, Catch::Contains("hold_s: expected a number in [0.01, 600]"));
  const BinaryResult w = run_binary("simulate --scenario figure-of-eight --window 0.001", "");
  CHECK(w.status == 2);
  CHECK_THAT(w.err, Catch::Contains("window_s: expected a number in [0.01, 600]"));
}
