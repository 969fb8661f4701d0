// The log reader: runs read back by name, unknown event kinds skipped, not
// guessed.
#include <catch2/catch.hpp>
#include <filesystem>

#include "server/store/log_reader.hpp"
#include "server/store/store.hpp"
#include "tests/store/helpers.hpp"

using namespace crowddrone;
using namespace crowddrone::server;
using crowddrone::test::exec;
using crowddrone::test::fresh;
namespace fs = std::filesystem;

TEST_CASE("every event kind reads back as itself, unknown kinds are skipped by name", "[store]") {
  const fs::path file = fresh("reader-events");
  std::int64_t run = 0;
  {
    Store store(file);
    run = store.begin_run({"figure-of-eight", "mob", "{}", 1, "simulated"});
    store.event(run, {1.0, sim::EventKind::ring_passed, 2, "{}"});
    store.event(run, {2.0, sim::EventKind::wall_spawned, 0, "{}"});
    store.event(run, {3.0, sim::EventKind::goal_reached, 0, "{}"});
    store.event(run, {4.0, sim::EventKind::collision, 1, "{}"});
    store.event(run, {5.0, sim::EventKind::member_left, 7, "{}"});
    REQUIRE(store.flush());
  }
  // Kinds written by another program (a later live server, say).
  const std::string r = std::to_string(run);
  exec(file, "INSERT INTO events (run, t, kind, idx, data) VALUES (" + r +
                 ", 6.0, 'aggregator_switched', 0, '{}'), (" + r +
                 ", 7.0, 'aggregator_switched', 0, '{}'), (" + r +
                 ", 8.0, 'member_joined', 9, '{}')");

  const StoredRun s = load_run(file, run);
  REQUIRE(s.log.events.size() == 5);
  const sim::EventKind expected[] = {sim::EventKind::ring_passed, sim::EventKind::wall_spawned,
                                     sim::EventKind::goal_reached, sim::EventKind::collision,
                                     sim::EventKind::member_left};
  for (std::size_t i = 0; i < 5; ++i) CHECK(s.log.events[i].kind == expected[i]);
  int departures = 0;
  for (const auto& e : s.log.events) departures += e.kind == sim::EventKind::member_left ? 1 : 0;
  CHECK(departures == 1);
  CHECK(s.skipped_events.at("aggregator_switched") == 2);
  CHECK(s.skipped_events.at("member_joined") == 1);
  CHECK(s.skipped_events.size() == 2);
}

TEST_CASE("the reader names the file in its errors", "[store]") {
  const fs::path file = fresh("reader-errors");
  CHECK_THROWS_WITH(load_run(file, 1), Catch::Contains(file.string()));
  { Store store(file); }
  CHECK_THROWS_WITH(load_run(file, 42), Catch::Contains(file.string()) && Catch::Contains("42"));
  CHECK(list_runs(file).empty());
}
