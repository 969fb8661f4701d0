// Configuration: the shipped file is the defaults; bad values name their key.
#include <catch2/catch.hpp>
#include <fstream>

#include "server/base/config.hpp"
#include "tests/support/scratch.hpp"

using namespace crowddrone::server;
namespace fs = std::filesystem;

namespace {
std::string error_of(const std::string& json) {
  const fs::path f = crowddrone::test::scratch_file("config-test.json");
  { std::ofstream(f) << json; }
  try {
    load_config(f);
    return "";
  } catch (const ConfigError& e) {
    return e.what();
  }
}
}  // namespace

TEST_CASE("config/crowddrone.json holds exactly the built-in defaults", "[config]") {
  const Config shipped = load_config(fs::path(CROWDDRONE_CONFIG_DIR) / "crowddrone.json");
  const Config defaults;
  CHECK(shipped.server.port == defaults.server.port);
  CHECK(shipped.server.bind == defaults.server.bind);
  CHECK(shipped.server.max_ws_frame_bytes == 4096);
  CHECK(shipped.database == "crowddrone.db");
  CHECK(shipped.run.aggregator == defaults.run.aggregator);
  CHECK(shipped.run.arena.hold_s == 1.0);
  CHECK(shipped.run.params.alpha == 0.94);
  CHECK(shipped.video.width == 640);
  CHECK(shipped.video.fps == 30);
  CHECK(shipped.video.jpeg_quality == 80);
  CHECK(shipped.limits.votes_per_s == 10);
  // Every mturk.* key, since hits and --recruit read them.
  const mturk::Settings& m = shipped.mturk;
  const mturk::Settings& d = defaults.mturk;
  CHECK(m.endpoint == d.endpoint);
  CHECK(m.live == d.live);
  CHECK(m.profile == d.profile);
  CHECK(m.url == d.url);
  CHECK(m.title == d.title);
  CHECK(m.description == d.description);
  CHECK(m.keywords == d.keywords);
  CHECK(m.duration_s == d.duration_s);
  CHECK(m.lifetime_s == d.lifetime_s);
  CHECK(m.auto_approve_s == d.auto_approve_s);
  CHECK(m.frame_height == d.frame_height);
  CHECK(m.min_approval == d.min_approval);
  CHECK(m.locale == d.locale);
  CHECK(m.exclude_previous == d.exclude_previous);
  CHECK(m.batch == d.batch);
  CHECK(m.margin == d.margin);
  CHECK(m.max_open_hits == d.max_open_hits);
  CHECK(m.budget_usd == d.budget_usd);
  CHECK(m.poll_s == d.poll_s);
}

TEST_CASE("mturk settings: checked, and text keys stay text", "[config]") {
  Config c;
  set_config_value(c, "mturk.url", "https://study.example/");
  CHECK(c.mturk.url == "https://study.example/");
  set_config_value(c, "mturk.budget_usd", "7.5");
  CHECK(c.mturk.budget_usd == 7.5);
  set_config_value(c, "mturk.locale", "CA");
  CHECK(c.mturk.locale == "CA");
  CHECK_THROWS_WITH(set_config_value(c, "mturk.endpoint", "ftp://x"),
                    Catch::Contains("mturk.endpoint"));
  CHECK_THROWS_WITH(set_config_value(c, "mturk.batch", "0"), Catch::Contains("mturk.batch"));
  CHECK_THROWS_WITH(set_config_value(c, "mturk.poll_s", "-1"), Catch::Contains("mturk.poll_s"));
  CHECK_THROWS_WITH(set_config_value(c, "mturk.url", "study.example"), Catch::Contains("https://"));
}

TEST_CASE("the janus keys: checked, shipped as the defaults", "[config]") {
  const Config shipped = load_config(fs::path(CROWDDRONE_CONFIG_DIR) / "crowddrone.json");
  const Config::Janus d;
  CHECK(shipped.janus.rtp_ports == d.rtp_ports);
  CHECK(shipped.janus.url == d.url);
  CHECK(shipped.janus.relays == d.relays);
  CHECK(shipped.janus.event_loops == d.event_loops);
  Config c;
  set_config_value(c, "janus.event_loops", "0");
  CHECK(c.janus.event_loops == 0);
  CHECK_THROWS(set_config_value(c, "janus.event_loops", "-1"));
  set_config_value(c, "janus.rtp_ports", "20000-20999");
  set_config_value(c, "janus.url", "/janus-ws/");
  set_config_value(c, "janus.relays", "10.0.0.2,10.0.0.3");
  CHECK(c.janus.rtp_ports == "20000-20999");
  CHECK(c.janus.url == "/janus-ws/");
  CHECK(c.janus.relays == std::vector<std::string>{"10.0.0.2", "10.0.0.3"});
  set_config_value(c, "janus.url", "wss://video.example.org/janus");
  CHECK(c.janus.url == "wss://video.example.org/janus");
  for (const char* bad :
       {"20000", "20000-", "30000-20000", "80-90", "20000-70000", "1-2-3", "20000-20999x"})
    CHECK_THROWS_WITH(set_config_value(c, "janus.rtp_ports", bad), Catch::Contains("LOW-HIGH"));
  CHECK_THROWS_WITH(set_config_value(c, "janus.url", "http://x/"), Catch::Contains("ws://"));
  CHECK_THROWS_WITH(set_config_value(c, "janus.relays", "10.0.0.256"),
                    Catch::Contains("IPv4 addresses"));
  CHECK_THROWS_WITH(set_config_value(c, "janus.relays", "::1"), Catch::Contains("IPv4"));
  CHECK(c.janus.relays == std::vector<std::string>{"10.0.0.2", "10.0.0.3"});  // unchanged
}

TEST_CASE("bad configuration values are errors naming the key", "[config]") {
  CHECK_THAT(error_of(R"({"run": {"hold_s": -1}})"),
             Catch::Contains("run.hold_s: expected a number in"));
  CHECK_THAT(error_of(R"({"server": {"port": "eighty"}})"),
             Catch::Contains("server.port: expected a whole number"));
  CHECK_THAT(error_of(R"({"server": {"prot": 80}})"), Catch::Contains("unknown key 'server.prot'"));
  CHECK_THAT(error_of(R"({"run": {"aggregator": "copeland"}})"),
             Catch::Contains("run.aggregator: unknown aggregator 'copeland' (valid: mob"));
  CHECK_THAT(error_of(R"({"run": {"bots": "optimal:x"}})"), Catch::Contains("run.bots: bad count"));
  CHECK_THAT(error_of(R"({"video": {"jpeg_quality": 0}})"), Catch::Contains("video.jpeg_quality"));
  CHECK_THAT(error_of("{oops"), Catch::Contains("not valid JSON"));
  CHECK(error_of(R"({"video": {"fps": 15}, "database": "x.db"})").empty());
}

TEST_CASE("flags set keys from text", "[config]") {
  Config c;
  set_config_value(c, "server.port", "9000");
  set_config_value(c, "run.aggregator", "leader");
  set_config_value(c, "database", "123");  // a string key keeps digits as text
  set_config_value(c, "run.bots", "optimal:3");
  CHECK(c.server.port == 9000);
  CHECK(c.run.aggregator == "leader");
  CHECK(c.database == "123");
  CHECK(c.run.bots == "optimal:3");
  CHECK_THROWS_WITH(set_config_value(c, "video.fps", "fast"),
                    Catch::Contains("video.fps: expected a number"));
  CHECK_THROWS_WITH(set_config_value(c, "nope", "1"), Catch::Contains("unknown key 'nope'"));
}
