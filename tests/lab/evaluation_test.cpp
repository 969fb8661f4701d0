// Evaluation end to end on a tiny design, sweeps, option parsing, and replay.
#include <catch2/catch.hpp>
#include <cstring>
#include <fstream>
#include <sstream>

#include "server/lab/replay.hpp"
#include "server/lab/report.hpp"
#include "server/store/log_reader.hpp"

using namespace crowddrone;
using namespace crowddrone::server;
namespace fs = std::filesystem;

namespace {
const fs::path config = CROWDDRONE_CONFIG_DIR;
fs::path fresh(const std::string& name) {
  const fs::path d =
      fs::temp_directory_path() / ("crowddrone-eval-" + name + "-" + std::to_string(::getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}
}  // namespace

TEST_CASE("sweep specs and sweep crowds", "[eval]") {
  CHECK(parse_sweep("malicious=0,0.1,0.5") == std::vector<double>{0, 0.1, 0.5});
  CHECK_THROWS_WITH(parse_sweep("evil=0.1"), Catch::Contains("expected malicious="));
  CHECK_THROWS_WITH(parse_sweep("malicious=0.1,x"), Catch::Contains("bad fraction 'x'"));
  CHECK_THROWS_WITH(parse_sweep("malicious=1.5"), Catch::Contains("bad fraction '1.5'"));
  CHECK_THROWS(parse_sweep("malicious="));
  CHECK(sweep_crowd("human:10", 0.3, false) == "human:7,malicious:3");
  CHECK(sweep_crowd("human:10", 0.0, true) == "human:10,flooder:1");
  CHECK(sweep_crowd("optimal:2,random:2", 0.5, false) == "optimal:2,malicious:2");
}

TEST_CASE("a tiny evaluation produces every file, paired seeds and a log that reports the same",
          "[eval]") {
  const fs::path dir = fresh("tiny");
  EvalSpec spec;
  spec.aggregators = {"mob", "borda"};
  spec.repeats = 2;
  spec.crowd = "human:4";
  spec.duration_s = 30;
  spec.seed = 5;
  std::vector<EvalRun> runs;
  int calls = 0;
  runs = evaluate(spec, config, dir / "eval.db", [&](int done, int total, double) {
    ++calls;
    CHECK(done <= total);
  });
  CHECK(calls == 8);
  REQUIRE(runs.size() == 8);  // 2 scenarios x 2 aggregators x 2 repeats
  for (const EvalRun& r : runs) {
    CHECK(r.seed == 5u + static_cast<unsigned>(r.repeat));  // the same seed per repeat
    CHECK(r.metrics.votes > 0);
    CHECK(r.run_id > 0);
  }
  write_report(runs, dir / "out", "test", config);
  for (const char* f : {"report.md", "runs.csv", "time_between_rings_s.png",
                        "positional_error_m.png", "reaction_time_s.png", "input_rate_per_min.png",
                        "trajectory_figure-of-eight_mob.png", "timeline_borda.png"})
    CHECK(fs::exists(dir / "out" / f));
  std::ifstream md(dir / "out" / "report.md");
  std::stringstream text;
  text << md.rdbuf();
  CHECK_THAT(text.str(), Catch::Contains("## figure-of-eight") && Catch::Contains("| mob |") &&
                             Catch::Contains("Bonferroni"));
  std::ifstream csv(dir / "out" / "runs.csv");
  int lines = 0;
  for (std::string line; std::getline(csv, line);) ++lines;
  CHECK(lines == 9);
  // The metrics from the stored log equal those of the run itself (report = evaluate).
  const StoredRun s = load_run(dir / "eval.db", runs[0].run_id);
  CHECK(s.mode == "simulated");
  CHECK(s.log.votes.size() == static_cast<std::size_t>(runs[0].metrics.votes));
}

TEST_CASE("replaying a simulated run with its own aggregator reproduces it bit for bit", "[eval]") {
  const fs::path dir = fresh("replay");
  EvalSpec spec;
  spec.scenarios = {"dynamic-blocked-path"};
  spec.aggregators = {"majority"};
  spec.repeats = 1;
  spec.crowd = "optimal:3,random:1,human:2";
  spec.duration_s = 40;
  spec.jobs = 1;
  std::vector<EvalRun> runs;
  runs = evaluate(spec, config, dir / "eval.db");
  const StoredRun original = load_run(dir / "eval.db", runs[0].run_id);
  const sim::Scenario sc = sim::find_scenario("dynamic-blocked-path", config);
  const sim::SimulationResult same = replay(original, sc, "majority");
  REQUIRE(same.log.samples.size() == original.log.samples.size());
  bool identical = true;
  for (std::size_t i = 0; i < same.log.samples.size(); ++i) {
    const auto& a = same.log.samples[i].position_m;
    const auto& b = original.log.samples[i].position_m;
    identical = identical && std::memcmp(&a, &b, sizeof a) == 0 &&
                same.log.samples[i].yaw_rad == original.log.samples[i].yaw_rad;
  }
  CHECK(identical);
  CHECK(same.log.decisions.size() == original.log.decisions.size());
  // Through another aggregator the same votes fly differently.
  const sim::SimulationResult other = replay(original, sc, "mob");
  CHECK(other.log.decisions.size() == original.log.votes.size());  // Mob decides every vote
  CHECK(other.log.samples.back().position_m.x != original.log.samples.back().position_m.x);
}
