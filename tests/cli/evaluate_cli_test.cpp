// `crowddrone evaluate`, `report`, `replay` and `calibrate` through the real binary.
#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "tests/support/run_binary.hpp"
#include "tests/support/scratch.hpp"
#include "tests/support/server_process.hpp"

namespace fs = std::filesystem;

namespace {
fs::path fresh(const std::string& name) { return crowddrone::test::scratch_dir("evalcli-" + name); }
}  // namespace

TEST_CASE("evaluate: bad options are clear usage errors", "[cli][eval]") {
  auto bad = [](const std::string& args, const std::string& message) {
    const auto r = run_binary("evaluate --out /tmp/crowddrone-never " + args);
    INFO(args << " -> " << r.err);
    CHECK(r.status == 2);
    CHECK_THAT(r.err, Catch::Contains(message));
  };
  bad("--repeats 0", "--repeats");
  bad("--repeats 2.5", "--repeats");
  bad("--sweep evil=0.1", "expected malicious=");
  bad("--sweep malicious=0.1,2", "bad fraction '2'");
  bad("--flooder", "--flooder needs --sweep");
  bad("--aggregators mob,copeland", "unknown aggregator 'copeland'");
  bad("--crowd pilots:3", "unknown crowd member kind");
  bad("--duration forever", "bad duration");
  CHECK(run_binary("evaluate --repeats 1").status == 2);  // --out is required
  CHECK(!fs::exists("/tmp/crowddrone-never"));
}

TEST_CASE("evaluate writes its report, and report and replay read any log, a live one too",
          "[cli][eval]") {
  const fs::path dir = fresh("e2e");
  const auto e = run_binary(
      "evaluate --scenarios figure-of-eight --aggregators mob,kemeny "
      "--repeats 2 --crowd human:3 --duration 20s --out " +
      (dir / "out").string());
  REQUIRE(e.status == 0);
  CHECK_THAT(e.err, Catch::Contains("4/4 runs") && Catch::Contains("report.md"));
  CHECK(fs::exists(dir / "out" / "report.md"));
  CHECK(fs::exists(dir / "out" / "evaluation.db"));

  const auto rep = run_binary("report --db " + (dir / "out" / "evaluation.db").string() + " --all");
  CHECK(rep.status == 0);
  CHECK_THAT(rep.out, Catch::Contains("## figure-of-eight") && Catch::Contains("| kemeny |"));
  const auto one = run_binary("report --db " + (dir / "out" / "evaluation.db").string() +
                              " --run 2 --out " + (dir / "one").string());
  CHECK(one.status == 0);
  CHECK(fs::exists(dir / "one" / "runs.csv"));
  CHECK(
      run_binary("report --db " + (dir / "out" / "evaluation.db").string() + " --run 99").status ==
      1);
  CHECK(run_binary("report --db " + (dir / "nothing.db").string()).status == 1);

  const auto rp = run_binary("replay --db " + (dir / "out" / "evaluation.db").string() +
                             " --run 1 --aggregator borda");
  REQUIRE(rp.status == 0);
  const auto j = nlohmann::json::parse(rp.out);
  // Two worker processes number the runs in the order they start them.
  const std::string original = j["original"]["aggregator"];
  CHECK((original == "mob" || original == "kemeny"));
  CHECK(j["replay"]["aggregator"] == "borda");
  CHECK(j["replay"]["metrics"]["votes"] == j["original"]["metrics"]["votes"]);
  CHECK(run_binary("replay --db " + (dir / "out" / "evaluation.db").string() +
                   " --run 1 --aggregator copeland")
            .status == 2);

  // A live log: a server with bots for two seconds, then report and replay it.
  {
    ServerProcess server(dir / "live.db", {"--bots", "optimal:3"});
    std::this_thread::sleep_for(std::chrono::milliseconds(2500));
    CHECK(server.stop(SIGTERM) == 0);
  }
  const auto live = run_binary("report --db " + (dir / "live.db").string());
  CHECK(live.status == 0);
  CHECK_THAT(live.out, Catch::Contains("| borda |"));
  const auto lr =
      run_binary("replay --db " + (dir / "live.db").string() + " --run 1 --aggregator leader");
  CHECK(lr.status == 0);
  fs::remove_all(dir);
}

TEST_CASE("calibrate fits a log's members, writes a model file, and that model flies",
          "[cli][calibrate]") {
  const fs::path dir = fresh("calibrate");
  REQUIRE(run_binary("evaluate --scenarios dynamic-blocked-path --aggregators borda --repeats 2 "
                     "--crowd human:8 --duration 3m --out " +
                     (dir / "out").string())
              .status == 0);
  const std::string db = (dir / "out" / "evaluation.db").string();
  const auto c = run_binary("calibrate --db " + db + " --out " + (dir / "model.json").string());
  INFO(c.out << c.err);
  REQUIRE(c.status == 0);
  CHECK_THAT(c.out, Catch::Contains("turn_tolerance_rad = ") &&
                        Catch::Contains("gaps within spells, less the shift, by AIC") &&
                        Catch::Contains("not fitted (defaults kept)"));
  const auto model = nlohmann::json::parse(std::ifstream(dir / "model.json"));
  CHECK_THAT(model["parameters"]["interval_mean_s"]["source"].get<std::string>(),
             Catch::StartsWith("fitted: " + db + " runs 1,2: "));
  CHECK(model["parameters"]["interval_mean_s"]["ci95"].size() == 2);
  // The defaults' spells and pace come back near their values.
  CHECK(model["parameters"]["interval_mean_s"]["value"].get<double>() == Approx(0.87).epsilon(0.1));
  const auto one =
      run_binary("calibrate --db " + db + " --run 2 --out " + (dir / "one.json").string());
  CHECK(one.status == 0);
  // The fitted model flies.
  const auto fly = run_binary("simulate --scenario figure-of-eight --crowd human@" +
                              (dir / "model.json").string() + ":4 --duration 20s");
  INFO(fly.err);
  CHECK(fly.status == 0);
  // Bad input: clear errors.
  CHECK(run_binary("calibrate --db " + db).status == 2);  // --out is required
  CHECK_THAT(run_binary("calibrate --db " + db + " --run x --out /tmp/x.json").err,
             Catch::Contains("option '--run' expects run ids"));
  CHECK_THAT(run_binary("calibrate --db " + db + " --pause-threshold 0 --out /tmp/x.json").err,
             Catch::Contains("--pause-threshold"));
  const auto none = run_binary("calibrate --db " + (dir / "none.db").string() + " --out " +
                               (dir / "x.json").string());
  CHECK(none.status == 1);
  CHECK(!fs::exists(dir / "x.json"));
  const auto bad_model = run_binary("simulate --scenario figure-of-eight --crowd human@" +
                                    (dir / "nothing.json").string() + ":4 --duration 5s");
  CHECK(bad_model.status != 0);
  CHECK_THAT(bad_model.err, Catch::Contains("cannot open the crowd model file"));
  fs::remove_all(dir);
}
