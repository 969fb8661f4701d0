// The human crowd model as a typed parameter set: its file, its ranges, the
// crowd spec that names a file, and what the defaults give a crowd.
#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "sim/bots.hpp"
#include "sim/crowd_model.hpp"
#include "sim/simulation.hpp"
#include "tests/support/scratch.hpp"

using namespace crowddrone;
using namespace crowddrone::sim;
namespace fs = std::filesystem;

namespace {

const fs::path config = CROWDDRONE_CONFIG_DIR;

fs::path write(const std::string& name, const std::string& text) {
  fs::path p = crowddrone::test::scratch_file("model-" + name + ".json");
  std::ofstream(p) << text;
  return p;
}

std::string read_error(const std::string& text) {
  const fs::path p = write("bad", text);
  try {
    read_human_model(p);
  } catch (const std::runtime_error& e) {
    fs::remove(p);
    return e.what();
  }
  fs::remove(p);
  return "no error";
}

}  // namespace

TEST_CASE("config/crowd/default.json is the built-in model, every value with its source",
          "[sim][model]") {
  const fs::path file = config / "crowd" / "default.json";
  REQUIRE(fs::exists(file));
  std::ifstream in(file);
  const nlohmann::json j = nlohmann::json::parse(in);
  // The file says what the code does: regenerate it from to_json(HumanModel{})
  // when a default changes (this message prints what it should be).
  INFO("expected config/crowd/default.json:\n" << to_json(HumanModel{}).dump(2));
  CHECK(read_human_model(file) == HumanModel{});
  CHECK(j == to_json(HumanModel{}));
  REQUIRE(j["parameters"].size() == human_parameters().size() + 1);  // + interval_law
  for (const auto& [name, entry] : j["parameters"].items()) {
    INFO(name);
    CHECK(entry["source"].get<std::string>().size() > 10);
  }
}

TEST_CASE("a model file: partial, ranges checked, unknown parameters refused", "[sim][model]") {
  const fs::path p = write("ok", R"({"model": "human", "parameters": {
      "turn_tolerance_rad": {"value": 0.9, "source": "fitted"},
      "interval_law": "gamma", "interval_shape": 2.5, "sees_drone": true}})");
  const HumanModel m = read_human_model(p);
  fs::remove(p);
  CHECK(m.turn_tolerance_rad == 0.9);
  CHECK(m.interval_law == IntervalLaw::gamma);
  CHECK(m.interval_shape == 2.5);
  CHECK(m.sees_drone);
  CHECK(m.reaction_median_s == HumanModel{}.reaction_median_s);  // missing: the default
  CHECK_THAT(read_error("{"), Catch::Contains("not valid JSON"));
  CHECK_THAT(read_error(R"({"parameters": {"patience": 1}})"),
             Catch::Contains("parameters.patience: unknown parameter (valid: interval_law, "));
  CHECK_THAT(read_error(R"({"parameters": {"mistake_rate": 1.5}})"),
             Catch::Contains("mistake_rate: expected a number in [0, 1]"));
  CHECK_THAT(read_error(R"({"parameters": {"mistake_rate": "a lot"}})"),
             Catch::Contains("parameters.mistake_rate: expected a number"));
  CHECK_THAT(read_error(R"({"parameters": {"interval_law": "weibull"}})"),
             Catch::Contains("expected exponential, gamma or lognormal"));
  CHECK_THAT(read_error(R"({"model": "robot", "parameters": {}})"),
             Catch::Contains("model: expected \"human\""));
  CHECK_THAT(read_error(R"({"parameters": {"interval_min_s": 1.0}})"),
             Catch::Contains("interval_min_s: expected less than interval_mean_s"));
  CHECK_THROWS_WITH(read_human_model("/nonexistent/model.json"),
                    Catch::Contains("cannot open the crowd model file"));
  HumanModel s;
  set_human_parameter(s, "reaction_median_s", 1.2);
  CHECK(s.reaction_median_s == 1.2);
  CHECK_THROWS_WITH(set_human_parameter(s, "reaction_median_s", -1),
                    Catch::Contains("reaction_median_s: expected a number in [0.01, 3]"));
  CHECK_THROWS_WITH(set_human_parameter(s, "nope", 1), Catch::Contains("valid: interval_law"));
}

TEST_CASE("human@FILE in a crowd spec: the members follow that model", "[sim][model]") {
  const fs::path p = write("spec", R"({"parameters": {"turn_tolerance_rad": 1.5}})");
  const CrowdSpec c = parse_crowd_spec("optimal:1,human@" + p.string() + ":3");
  CHECK(c.kinds ==
        std::vector<BotKind>{BotKind::optimal, BotKind::human, BotKind::human, BotKind::human});
  CHECK(c.human.turn_tolerance_rad == 1.5);
  CHECK(c.human_file == p.string());
  CHECK(parse_crowd_spec("human:2").human == HumanModel{});
  CHECK_THROWS_WITH(parse_crowd_spec("human@" + p.string() + ":1,human:1"),
                    Catch::Contains("one human model per crowd"));
  CHECK_THROWS_WITH(parse_crowd_spec("human@:1"), Catch::Contains("needs a model file"));
  CHECK_THROWS_WITH(parse_crowd_spec("human@/nonexistent.json:1"),
                    Catch::Contains("cannot open the crowd model file"));
  fs::remove(p);
}

TEST_CASE("the default model gives the paper's 40 votes per member per minute within 10%",
          "[sim][model]") {
  // Paper, section 5: "the mean crowd input rate is 40 votes per minute"
  // per member. Eight members, five minutes, ten seeds (late joiners, a
  // quarter of the crowd arriving within the first minute, cost about 2.5%).
  const Scenario s = find_scenario("figure-of-eight", config);
  double rate = 0;
  for (std::uint64_t seed = 1; seed <= 10; ++seed) {
    SimulationSpec spec;
    spec.crowd = parse_crowd("human:8");
    spec.duration_s = 300;
    spec.arena.seed = seed;
    const SimulationResult r = simulate(s, spec);
    REQUIRE(r.metrics.input_rate_per_member_per_min);
    rate += *r.metrics.input_rate_per_member_per_min / 10;
  }
  CHECK(rate == Approx(40).epsilon(0.10));
}

TEST_CASE(
    "members differ by the model's spreads, and a member who sees the drone votes less "
    "when it already does what they want",
    "[sim][model]") {
  const Scenario s = find_scenario("figure-of-eight", config);
  auto run = [&](const HumanModel& m) {
    SimulationSpec spec;
    spec.crowd = parse_crowd("human:8");
    spec.human = m;
    spec.duration_s = 180;
    spec.arena.seed = 4;
    return simulate(s, spec);
  };
  // Per-member vote counts: with a pace spread of 1 (a factor of e either
  // way for one member in three), members' rates differ far more.
  auto spread_of_counts = [](const SimulationResult& r) {
    std::vector<double> n(8, 0);
    for (const VoteRecord& v : r.log.votes) n[v.member] += 1;
    double mean = 0, var = 0;
    for (double x : n) mean += x / 8;
    for (double x : n) var += (x - mean) * (x - mean) / 7;
    return std::sqrt(var) / mean;
  };
  HumanModel alike, varied;
  varied.pace_spread = 1.0;
  const double cv_alike = spread_of_counts(run(alike)), cv_varied = spread_of_counts(run(varied));
  INFO("coefficient of variation of votes per member: alike " << cv_alike << ", varied "
                                                              << cv_varied);
  CHECK(cv_varied > 1.5 * cv_alike);
  // Seeing the drone: fewer votes in all (content members skip half of theirs).
  HumanModel sees;
  sees.sees_drone = true;
  sees.discontent_repeat = 0;
  const auto blind = run(alike).metrics.votes, seeing = run(sees).metrics.votes;
  INFO("votes blind " << blind << ", seeing " << seeing);
  CHECK(seeing < 0.9 * blind);
  // And pressing again when it does something else: more votes, in time
  // order, and none while the member is gone.
  HumanModel insists;
  insists.sees_drone = true;
  insists.content_skip = 0;
  insists.discontent_repeat = 1;
  insists.repeat_after_s = 2.5;
  const SimulationResult again = run(insists);
  CHECK(again.metrics.votes > 1.1 * blind);
  int departures = 0;
  for (const Event& e : again.log.events) {
    if (e.kind != EventKind::member_left) continue;
    ++departures;
    for (const VoteRecord& v : again.log.votes)
      if (v.member == static_cast<agg::MemberId>(e.index) && v.t_s > e.t_s) {
        INFO("member " << e.index << " left at " << e.t_s << ", voted at " << v.t_s);
        CHECK(v.t_s - e.t_s > insists.leave_after_s - 1.0);  // back after a long pause
        break;
      }
  }
  CHECK(departures > 0);
}
