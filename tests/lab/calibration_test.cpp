// calibrate recovers a crowd model it did not see: crowds simulated with
// known parameters are logged, calibrated from the log, and every fitted
// parameter must come back within a stated tolerance (the test fails when a
// fit is biased beyond it).
#include <sqlite3.h>
#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <optional>
#include <vector>

#include "server/lab/calibration.hpp"
#include "server/lab/evaluation.hpp"
#include "server/store/log_reader.hpp"
#include "server/store/sqlite.hpp"
#include "tests/support/scratch.hpp"

using namespace crowddrone;
using namespace crowddrone::server;
namespace fs = std::filesystem;

namespace {

const fs::path config = CROWDDRONE_CONFIG_DIR;

// What the live server logs beside a flight: each member as a worker of the
// run (workers) and its page's video lag every 10 s (video_lag), here
// `lag_ms` for every member of every run.
void log_video_lag(const fs::path& db, double lag_ms) {
  sqlite::Connection c = sqlite::Connection::open(db, SQLITE_OPEN_READWRITE);
  std::vector<std::pair<std::int64_t, std::int64_t>> members;
  {
    sqlite::Statement s = c.prepare("SELECT DISTINCT run, worker FROM votes ORDER BY run, worker");
    while (s.step()) members.emplace_back(s.int64(0), s.int64(1));
  }
  c.exec("BEGIN");
  for (const auto& [run, worker] : members) {
    // (a simulated run lists its members already; the name is the workers row's)
    sqlite::Statement w = c.prepare(
        "INSERT OR IGNORE INTO workers (run, worker, name, kind, joined_t) "
        "VALUES (?, ?, 'bot-' || ?, 'human', 0)");
    w.bind(1, run);
    w.bind(2, worker);
    w.bind(3, worker);
    w.step();
    sqlite::Statement named = c.prepare("SELECT name FROM workers WHERE run = ? AND worker = ?");
    named.bind(1, run);
    named.bind(2, worker);
    REQUIRE(named.step());
    const std::string name = named.text(0);
    for (int k = 0; k < 30; ++k) {
      sqlite::Statement v = c.prepare(
          "INSERT INTO video_lag (run, worker, assignment, at, lag_p50_ms, lag_p95_ms, fps, "
          "reports) VALUES (?, ?, '', ?, ?, ?, 28, 5)");
      v.bind(1, run);
      v.bind(2, name);
      v.bind(3, 1.7e9 + 10.0 * k);
      v.bind(4, lag_ms * (0.9 + 0.2 * (k % 5) / 4));  // 0.9..1.1 of it, median 1
      v.bind(5, lag_ms * 1.5);
      v.step();
    }
  }
  c.exec("COMMIT");
}

// Logs `repeats` runs of eight members of `truth` in both scenarios and
// calibrates from the file (with their pages' video lag, when given).
Calibration recover(const sim::HumanModel& truth, const std::string& name, int repeats,
                    std::optional<double> lag_ms = std::nullopt) {
  const fs::path dir = crowddrone::test::scratch_dir("calib-" + name);
  { std::ofstream(dir / "truth.json") << sim::to_json(truth).dump(2); }
  EvalSpec spec;
  spec.aggregators = {"borda"};
  spec.repeats = repeats;
  spec.crowd = "human@" + (dir / "truth.json").string() + ":8";
  spec.duration_s = 300;
  spec.seed = 11;
  evaluate(spec, config, dir / "log.db");
  if (lag_ms) log_video_lag(dir / "log.db", *lag_ms);
  std::vector<sim::Scenario> scenarios;
  std::vector<CalibrationRun> runs;
  const std::vector<std::int64_t> ids = list_runs(dir / "log.db");
  scenarios.reserve(ids.size());
  for (std::int64_t id : ids) {
    StoredRun r = load_run(dir / "log.db", id);
    scenarios.push_back(sim::find_scenario(r.scenario, config));
    runs.push_back({std::move(r), nullptr});
  }
  for (std::size_t i = 0; i < runs.size(); ++i) runs[i].scenario = &scenarios[i];
  Calibration c = calibrate(runs);
  fs::remove_all(dir);
  return c;
}

const FittedParameter& fitted(const Calibration& c, const std::string& name) {
  for (const FittedParameter& f : c.fitted)
    if (f.name == name) return f;
  FAIL("not fitted: " << name);
  return c.fitted.front();
}

// A fitted parameter expected within `tolerance` of the truth (relative to
// it, or absolute), and, with `interval`, its interval holding the truth.
struct Expected {
  const char* name;
  double truth, tolerance;
  bool relative = false, interval = false;
};

void check_recovered(const Calibration& c, std::initializer_list<Expected> expect) {
  for (const Expected& e : expect) {
    const FittedParameter& f = fitted(c, e.name);
    INFO(e.name << ": fitted " << f.value << " [" << f.lo << ", " << f.hi << "], truth "
                << e.truth);
    CHECK(std::abs(f.value - e.truth) <= (e.relative ? e.tolerance * e.truth : e.tolerance));
    if (e.interval) {
      CHECK(f.lo <= e.truth);
      CHECK(f.hi >= e.truth);
    }
  }
}

}  // namespace

TEST_CASE("calibrate recovers the parameters of a simulated crowd", "[calibrate]") {
  sim::HumanModel truth;
  truth.interval_law = sim::IntervalLaw::gamma;
  truth.interval_shape = 2.0;
  truth.interval_mean_s = 1.1;
  truth.interval_min_s = 0.2;
  truth.active_mean_s = 15;
  truth.pause_mean_s = 7;
  truth.leave_after_s = 12;
  truth.reaction_median_s = 1.0;
  truth.reaction_sigma = 0.2;
  truth.turn_tolerance_rad = 0.6;
  truth.tolerance_spread = 0;
  truth.mistake_rate = 0.1;
  const Calibration c = recover(truth, "gamma", 6);
  INFO(describe(c));
  CHECK(c.model.interval_law == sim::IntervalLaw::gamma);
  // Each parameter within its tolerance of the truth.
  check_recovered(c, {
                         {"interval_min_s", 0.2, 0.02},
                         {"interval_mean_s", 1.1, 0.05, true},
                         {"interval_shape", 2.0, 0.15, true},
                         {"pause_mean_s", 7, 0.15, true},
                         {"active_mean_s", 15, 0.20, true},
                         {"leave_after_s", 12, 2.0},
                         {"late_join_fraction", 0.25, 0.15},
                         {"turn_tolerance_rad", 0.6, 0.15, true},
                         {"mistake_rate", 0.1, 0.04},
                         {"reaction_median_s", 1.0, 0.15, true},
                         {"turn_release_ratio", 1.0, 0.1},
                         {"reaction_sigma", 0.2, 0.1},
                         {"tolerance_spread", 0.0, 0.15},
                     });
  // The model file it writes flies: it reads back as the fitted model.
  const nlohmann::json j = to_json(c, "test");
  CHECK(sim::human_model_from_json(j, "test") == c.model);
  CHECK_THAT(j["parameters"]["turn_tolerance_rad"]["source"].get<std::string>(),
             Catch::StartsWith("fitted: test: maximum likelihood of the votes"));
  CHECK(j["calibration"]["interval_laws"][0]["law"] == "gamma");
  // The hold's ratio as fitted, before the model's cap at 1.
  REQUIRE(c.judgement);
  CHECK(j["calibration"]["judgement"]["release_ratio"]["value"].get<double>() ==
        Approx(c.judgement->release_ratio.value));
}

TEST_CASE("calibrate finds lognormal gaps and members who differ in pace", "[calibrate]") {
  sim::HumanModel truth;
  truth.interval_law = sim::IntervalLaw::lognormal;
  truth.interval_shape = 0.6;
  truth.pace_spread = 0.4;
  // 64 members (the scenarios share each repeat's crowd): the geometric mean
  // of their paces has a standard error of 0.4 / sqrt(64) = 5%.
  const Calibration c = recover(truth, "spread", 8);
  INFO(describe(c));
  CHECK(c.model.interval_law == sim::IntervalLaw::lognormal);
  CHECK(fitted(c, "interval_shape").value == Approx(0.6).epsilon(0.15));
  CHECK(fitted(c, "pace_spread").value == Approx(0.4).epsilon(0.35));
  CHECK(fitted(c, "interval_mean_s").value == Approx(truth.interval_mean_s).epsilon(0.12));
  // Too little to fit: a clear error.
  CHECK_THROWS_WITH(calibrate({}), Catch::Contains("too few votes"));
}

TEST_CASE("calibrate fits the view's delay from the pages' video lag, and the reaction net of it",
          "[calibrate]") {
  // Members who see the drone 0.8 s late and react in 0.7 s: a log without the lag
  // reads one reaction of about 1.5 s (less the default view delay it assumes); with
  // their pages' lag the two parts come apart.
  sim::HumanModel truth;
  truth.view_delay_s = 0.8;
  const Calibration folded = recover(truth, "nolag", 3);
  INFO(describe(folded));
  CHECK(fitted(folded, "reaction_median_s").value > 1.1);
  CHECK_THAT(describe(folded), Catch::Contains("no video lag"));
  const Calibration c = recover(truth, "lag", 4, 800.0);
  INFO(describe(c));
  check_recovered(c, {
                         {"view_delay_s", 0.8, 0.02},
                         {"reaction_median_s", 0.7, 0.15},
                     });
  CHECK(fitted(c, "view_delay_spread").value < 0.1);  // all alike
  CHECK(c.model.view_delay_s == Approx(0.8).margin(0.02));
}

TEST_CASE("calibrate recovers the side members keep to at walls", "[calibrate]") {
  sim::HumanModel truth;
  truth.wall_side_habit = 0.7;
  truth.left_share = 0.7;
  truth.wall_search_mean_s = 2.5;
  const Calibration c = recover(truth, "habits", 8);
  INFO(describe(c));
  // A member's decision is read at the typical reaction, a moment off its
  // own: some of its votes for the opening read as votes for its side and
  // the other way round, which the fit takes for a longer search by fewer
  // members (0.61 and 3.5 s here).
  check_recovered(c, {
                         {"wall_side_habit", 0.7, 0.15, false, true},
                         {"left_share", 0.7, 0.2, false, true},
                         {"wall_search_mean_s", 2.5, 1.5, false, true},
                         // (the votes that saw a wall ahead are not the judgement's)
                         {"mistake_rate", 0.08, 0.04},
                     });
}

TEST_CASE("calibrate finds no side habit where members have none", "[calibrate]") {
  const Calibration c = recover(sim::HumanModel{}, "nohabit", 6);
  INFO(describe(c));
  CHECK(fitted(c, "wall_side_habit").value <= 0.15);
  // No hold either, but members whose tolerances differ (the default's
  // spread of 0.3): a member's last turn says its tolerance is low, which
  // the likelihood, drawing each vote's tolerance afresh, reads as a little
  // hold (judgement.hpp).
  const FittedParameter& ratio = fitted(c, "turn_release_ratio");
  INFO("turn_release_ratio: fitted " << ratio.value << " [" << ratio.lo << ", " << ratio.hi << "]");
  CHECK(ratio.value >= 0.8);
}

TEST_CASE("calibrate recovers how long members hold a turn", "[calibrate]") {
  sim::HumanModel truth;
  truth.turn_release_ratio = 0.5;
  truth.release_spread = 0.2;
  const Calibration c = recover(truth, "hold", 6);
  INFO(describe(c));
  // The hold, and what a regression on the error at one lag misreads it as
  // (a lower tolerance, more random votes, members all alike), each within
  // its tolerance of the truth.
  check_recovered(c, {
                         {"turn_release_ratio", 0.5, 0.12, false, true},
                         {"release_spread", 0.2, 0.25, false, true},
                         {"turn_tolerance_rad", 0.4, 0.06, false, true},
                         {"tolerance_spread", 0.3, 0.15},
                         {"mistake_rate", 0.08, 0.03},
                         {"reaction_median_s", 0.7, 0.1},
                     });
  // The regression alone reads the hold as a tolerance far lower.
  REQUIRE(c.tolerance);
  CHECK(c.tolerance->threshold.value < 0.8 * truth.turn_tolerance_rad);
}
