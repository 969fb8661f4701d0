// Evaluation end to end on a tiny design, sweeps, option parsing, and replay.
#include <catch2/catch.hpp>
#include <cstring>
#include <fstream>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

#include "server/lab/replay.hpp"
#include "server/lab/report.hpp"
#include "server/store/log_reader.hpp"
#include "tests/support/scratch.hpp"

using namespace crowddrone;
using namespace crowddrone::server;
namespace fs = std::filesystem;

namespace {
const fs::path config = CROWDDRONE_CONFIG_DIR;
fs::path fresh(const std::string& name) { return crowddrone::test::scratch_dir("eval-" + name); }
}  // namespace

TEST_CASE("sweep specs and sweep crowds", "[eval]") {
  CHECK(parse_sweep("malicious=0,0.1,0.5").parameter == "malicious");
  CHECK(parse_sweep("malicious=0,0.1,0.5").values == std::vector<double>{0, 0.1, 0.5});
  CHECK_THROWS_WITH(parse_sweep("evil=0.1"), Catch::Contains("expected malicious="));
  CHECK_THROWS_WITH(parse_sweep("evil=0.1"), Catch::Contains("human.turn_tolerance_rad"));
  const Sweep h = parse_sweep("human.turn_tolerance_rad=0.2,0.5,1");
  CHECK(h.parameter == "human.turn_tolerance_rad");
  CHECK(h.values == std::vector<double>{0.2, 0.5, 1});
  CHECK_THROWS_WITH(
      parse_sweep("human.turn_tolerance_rad=5"),
      Catch::Contains("bad value '5' (expected 0.01..3.1 for human.turn_tolerance_rad)"));
  CHECK_THROWS_WITH(parse_sweep("human.patience=1"), Catch::Contains("expected malicious="));
  CHECK_THROWS_WITH(parse_sweep("human.turn_tolerance_rad"), Catch::Contains("got 'human."));
  CHECK_THROWS_WITH(parse_sweep("human.sees_drone=0,0.3"),
                    Catch::Contains("expected 0 or 1 for human.sees_drone"));
  CHECK_THROWS_WITH(parse_sweep("human.reaction_median_s=0.5,0.5"),
                    Catch::Contains("value '0.5' given twice"));
  // Every point must be a valid model, the rules between parameters too.
  CHECK_THAT(check_sweep(parse_sweep("human.interval_mean_s=0.5,0.1"), sim::HumanModel{}),
             Catch::Contains("--sweep human.interval_mean_s=0.1: interval_min_s: expected less "
                             "than interval_mean_s"));
  CHECK(check_sweep(parse_sweep("human.interval_mean_s=0.5,2"), sim::HumanModel{}).empty());
  // The swept model: only that parameter changes.
  const sim::HumanModel base;
  sim::HumanModel want = base;
  want.reaction_median_s = 1.5;
  CHECK(swept_model(base, "human.reaction_median_s", 1.5) == want);
  CHECK(swept_model(base, "malicious", 0.5) == base);
  CHECK(swept_model(base, "human.reaction_median_s", std::nullopt) == base);
  CHECK_THROWS_WITH(parse_sweep("malicious=0.1,x"), Catch::Contains("bad fraction 'x'"));
  CHECK_THROWS_WITH(parse_sweep("malicious=1.5"), Catch::Contains("bad fraction '1.5'"));
  CHECK_THROWS(parse_sweep("malicious="));
  CHECK(sweep_crowd("human:10", 0.3, false) == "human:7,malicious:3");
  CHECK(sweep_crowd("human:10", 0.0, true) == "human:10,flooder:1");
  CHECK(sweep_crowd("optimal:2,random:2", 0.5, false) == "optimal:2,malicious:2");
}

TEST_CASE("the paper's findings: holds, reversed, not significant, n/a", "[eval]") {
  const Finding& fastest = paper_findings()[0];  // Borda fastest between rings (lower is better)
  REQUIRE(std::string(fastest.subject) == "borda");
  // (Its metric is censored, so it is judged by ranks: eight runs a side can be told apart
  // at 0.01, five cannot.)
  const std::vector<double> quick = {5.0, 5.2, 4.9, 5.1, 5.0, 4.8, 5.3, 5.05},
                            slow = {8.0, 8.3, 7.9, 8.1, 8.2, 8.4, 7.8, 8.05},
                            same = {5.1, 4.9, 5.0, 5.2, 5.0, 4.85, 5.25, 5.02};
  using Values = std::map<std::string, std::vector<double>>;
  CHECK(judge(fastest, Values{{"borda", quick}, {"mob", slow}, {"leader", slow}}, 0.01) ==
        Verdict::holds);
  // One rival no different: not significant; one rival better: reversed.
  CHECK(judge(fastest, Values{{"borda", quick}, {"mob", same}, {"leader", slow}}, 0.01) ==
        Verdict::not_significant);
  CHECK(judge(fastest, Values{{"borda", slow}, {"mob", quick}, {"leader", slow}}, 0.01) ==
        Verdict::reversed);
  // Other aggregators are not rivals; without a rival or with one value, n/a.
  CHECK(judge(fastest, Values{{"borda", quick}, {"kemeny", slow}}, 0.01) ==
        Verdict::not_applicable);
  CHECK(judge(fastest, Values{{"borda", {5.0}}, {"mob", slow}}, 0.01) == Verdict::not_applicable);
  CHECK(judge(fastest, Values{{"mob", slow}}, 0.01) == Verdict::not_applicable);
  // Censored runs (fewer than two rings: +infinity) count, behind every measured one: a
  // rival that never passed two rings is beaten (dropped, it would leave the claim n/a), as
  // is one that did so once in eight runs; a subject that never did is beaten by all.
  const double never = std::numeric_limits<double>::infinity();
  const std::vector<double> stuck(8, never);
  std::vector<double> once(7, never);
  once.push_back(6.0);
  CHECK(judge(fastest, Values{{"borda", quick}, {"mob", stuck}, {"leader", slow}}, 0.01) ==
        Verdict::holds);
  CHECK(judge(fastest, Values{{"borda", quick}, {"mob", once}}, 0.01) == Verdict::holds);
  CHECK(judge(fastest, Values{{"borda", stuck}, {"mob", slow}}, 0.01) == Verdict::reversed);
  CHECK(judge(fastest, Values{{"borda", stuck}, {"mob", stuck}}, 0.01) == Verdict::not_significant);
  // A metric that is not censored is judged by Welch on the means, as before.
  const Finding& precise = paper_findings()[2];
  REQUIRE(std::string(precise.metric) == "positional_error_m");
  CHECK(judge(precise, Values{{"majority", {1.0, 1.1, 0.9}}, {"leader", {2.0, 2.1, 1.9}}}, 0.01) ==
        Verdict::holds);
  // "Most inactive" is higher-is-worse turned round: the subject must be higher.
  const Finding& inactive = paper_findings()[3];
  REQUIRE(std::string(inactive.subject) == "leader");
  CHECK(judge(inactive, Values{{"leader", slow}, {"mob", quick}, {"borda", quick}}, 0.01) ==
        Verdict::holds);
  CHECK(to_string(Verdict::not_significant) == "not significant");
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
  fs::remove_all(dir);
}

TEST_CASE("a sweep of a human model parameter runs, records and reports every point", "[eval]") {
  const fs::path dir = fresh("sweep");
  EvalSpec spec;
  spec.scenarios = {"figure-of-eight"};
  spec.aggregators = {"borda", "mob"};
  spec.repeats = 2;
  spec.crowd = "human:6";
  spec.duration_s = 40;
  spec.sweep = parse_sweep("human.turn_tolerance_rad=0.1,1.2");
  const std::vector<EvalRun> runs = evaluate(spec, config, dir / "eval.db");
  REQUIRE(runs.size() == 8);
  std::map<double, double> votes_per_point, turns_per_point;
  for (const EvalRun& r : runs) {
    REQUIRE(r.point.has_value());
    CHECK(r.swept == "human.turn_tolerance_rad");
    // The run's own parameters record the sweep and the model it flew.
    const StoredRun s = load_run(dir / "eval.db", r.run_id);
    const auto p = nlohmann::json::parse(s.params_json);
    CHECK(p["sweep"]["parameter"] == "human.turn_tolerance_rad");
    CHECK(p["sweep"]["value"] == *r.point);
    CHECK(p["human"]["turn_tolerance_rad"] == *r.point);
    CHECK(p["human"]["interval_mean_s"] == sim::HumanModel{}.interval_mean_s);
    for (const sim::VoteRecord& v : s.log.votes) {
      votes_per_point[*r.point] += 1;
      if (v.action == agg::Action::left || v.action == agg::Action::right)
        turns_per_point[*r.point] += 1;
    }
  }
  // The parameter does what it says: a member tolerating 0.1 rad turns far
  // more often than one tolerating 1.2 rad.
  REQUIRE(votes_per_point.size() == 2);
  const double tight = turns_per_point[0.1] / votes_per_point[0.1];
  const double loose = turns_per_point[1.2] / votes_per_point[1.2];
  INFO("turn share at 0.1 rad " << tight << ", at 1.2 rad " << loose);
  CHECK(tight > loose + 0.2);
  write_report(runs, dir / "out", "sweep", config);
  std::ifstream md(dir / "out" / "report.md");
  std::stringstream text;
  text << md.rdbuf();
  CHECK_THAT(text.str(), Catch::Contains("## figure-of-eight, human.turn_tolerance_rad 0.1") &&
                             Catch::Contains("## figure-of-eight, human.turn_tolerance_rad 1.2") &&
                             Catch::Contains("## Sweep: human.turn_tolerance_rad") &&
                             Catch::Contains("## The paper's findings") &&
                             Catch::Contains("| Borda least stationary | figure-of-eight |"));
  CHECK(fs::exists(dir / "out" / "positional_error_m_turn_tolerance_rad_0.1.png"));
  CHECK(fs::exists(dir / "out" / "sweep_figure-of-eight_positional_error_m.png"));
  // Speed and stationary time against the swept parameter, every run counted.
  CHECK(fs::exists(dir / "out" / "sweep_figure-of-eight_rings_per_min.png"));
  CHECK(fs::exists(dir / "out" / "sweep_figure-of-eight_stationary_s_per_min.png"));
  CHECK_THAT(text.str(), Catch::Contains(" changes at |"));
  // No claim unjudged where some runs have the metric: at a point where any
  // run passed two rings, time between rings gets a verdict, the runs that
  // did not ranked slower (censored), not dropped.
  std::map<double, int> measured, censored;
  for (const EvalRun& r : runs) ++(r.metrics.time_between_rings_s ? measured : censored)[*r.point];
  // The claim's cells in a report: "", claim, scenario, one per point, changes at.
  const auto row_of = [](const std::string& report) {
    std::vector<std::string> cells;
    std::istringstream lines(report);
    for (std::string line; std::getline(lines, line);)
      if (line.rfind("| Borda fastest between rings | figure-of-eight |", 0) == 0) {
        std::istringstream parts(line);
        for (std::string cell; std::getline(parts, cell, '|');) cells.push_back(cell);
      }
    return cells;
  };
  const std::vector<std::string> cells = row_of(text.str());
  INFO("measured at 0.1: " << measured[0.1] << ", censored " << censored[0.1]
                           << "; at 1.2: " << measured[1.2] << ", censored " << censored[1.2]);
  REQUIRE(cells.size() >= 5);
  const double points[] = {0.1, 1.2};
  for (int i = 0; i < 2; ++i) {
    INFO("at " << points[i] << ": " << cells[3 + i]);
    CHECK((measured[points[i]] > 0) == (cells[3 + i].find("n/a") == std::string::npos));
  }
  // A point where some runs passed two rings and some did not (as under a
  // longer delay): the runs' first repeats made censored, the claim is still
  // judged there, and the report counts them.
  REQUIRE(measured[1.2] == 4);
  std::vector<EvalRun> mixed = runs;
  for (EvalRun& r : mixed)
    if (*r.point == 1.2 && r.repeat == 0) r.metrics.time_between_rings_s.reset();
  write_report(mixed, dir / "mixed", "sweep", config);
  std::ifstream mixed_md(dir / "mixed" / "report.md");
  std::stringstream mixed_text;
  mixed_text << mixed_md.rdbuf();
  const std::vector<std::string> mixed_cells = row_of(mixed_text.str());
  REQUIRE(mixed_cells.size() >= 5);
  INFO("at 1.2, two of four censored: " << mixed_cells[4]);
  CHECK(mixed_cells[4].find("n/a") == std::string::npos);
  CHECK_THAT(mixed_text.str(), Catch::Contains("+1 censored"));
  fs::remove_all(dir);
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
  fs::remove_all(dir);
}
