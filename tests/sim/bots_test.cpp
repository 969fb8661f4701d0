// Simulated crowd members: the crowd spec, and what each kind decides.
#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>

#include "sim/bots.hpp"
#include "sim/simulation.hpp"

using namespace crowddrone;
using namespace crowddrone::sim;

namespace {

DroneState facing(Vec2 p, double yaw) {
  DroneState s;
  s.position_m = {p.x, p.y, 1.3};
  s.rotation = {std::cos(yaw), -std::sin(yaw), 0, std::sin(yaw), std::cos(yaw), 0, 0, 0, 1};
  return s;
}

// The first vote a fresh bot of `kind` casts (it waits U(0.2, 2) s for it).
agg::Action first_vote(BotKind kind, const Observation& o, std::uint64_t seed = 1) {
  Bot bot(kind, seed);
  for (double t = 0; t < 3; t += 0.001)
    if (auto a = bot.poll(t, o)) return *a;
  FAIL("no vote within 3 s");
  return agg::Action::forward;
}

}  // namespace

TEST_CASE("crowd specs", "[sim]") {
  const auto c = parse_crowd("optimal:5,malicious:1");
  REQUIRE(c.size() == 6);
  CHECK(c[0] == BotKind::optimal);
  CHECK(c[5] == BotKind::malicious);
  CHECK(parse_crowd("random") == std::vector<BotKind>{BotKind::random});
  CHECK(parse_crowd("idle:2,optimal:0").size() == 2);
  for (const char* bad :
       {"", "robot:2", "optimal:x", "optimal:-1", "optimal:5,", "optimal:1.5", "optimal:5:2"}) {
    INFO(bad);
    CHECK_THROWS_WITH(parse_crowd(bad), Catch::Contains("optimal, random, malicious, idle") ||
                                            Catch::Contains("expected a whole number"));
  }
}

TEST_CASE("an optimal member votes forward on course and turns towards the path", "[sim]") {
  Scenario s;
  s.kind = "dynamic-blocked-path";
  s.interior = {-2, 42, -11, 11};
  s.start = {0, 0};
  s.goal = {40, 0};
  Progress progress;
  const DroneState ahead = facing({0, 0}, 0.0);
  CHECK(first_vote(BotKind::optimal, {s, progress, ahead}) == agg::Action::forward);
  const DroneState left_of = facing({0, 0}, -1.5);  // the goal is to its left
  CHECK(first_vote(BotKind::optimal, {s, progress, left_of}) == agg::Action::left);
  const DroneState right_of = facing({0, 0}, 1.5);
  CHECK(first_vote(BotKind::optimal, {s, progress, right_of}) == agg::Action::right);
  // A malicious member steers away: it turns when on course, and goes forward facing away.
  const agg::Action m = first_vote(BotKind::malicious, {s, progress, ahead});
  CHECK((m == agg::Action::left || m == agg::Action::right));
  CHECK(first_vote(BotKind::malicious, {s, progress, facing({0, 0}, 3.1)}) == agg::Action::forward);
}

TEST_CASE("an optimal member aims for the gap in a wall that has appeared", "[sim]") {
  Scenario s;
  s.kind = "dynamic-blocked-path";
  s.interior = {-2, 42, -11, 11};
  s.goal = {40, 0};
  Progress progress;
  // Sections at y = -3, 3 and 9: the gap is y in [-11, -6.8], centre -8.9.
  for (double y : {-3.0, 3.0, 9.0}) progress.walls.push_back({{9.0, y, 1.5}, {1.6, 7.6, 3.0}});
  const DroneState d = facing({6.5, 0}, 0.0);
  const Vec2 target = pursuit_target({s, progress, d});
  CHECK(target.y < -1.0);  // heading for the gap's side
  CHECK(first_vote(BotKind::optimal, {s, progress, d}) == agg::Action::right);
  // Past the wall, the goal again.
  const DroneState past = facing({12.0, -8.9}, 0.0);
  CHECK(pursuit_target({s, progress, past}).y > -8.9);
}

TEST_CASE("members wait U(0.2, 2.0) s between votes, and idle members never vote", "[sim]") {
  Scenario s;
  s.kind = "dynamic-blocked-path";
  s.goal = {40, 0};
  Progress progress;
  const DroneState d = facing({0, 0}, 0.0);
  for (BotKind kind : {BotKind::optimal, BotKind::random, BotKind::malicious}) {
    Bot bot(kind, 42);
    std::vector<double> times;
    for (int i = 0; i < 200'000; ++i)
      if (bot.poll(i * 0.001, {s, progress, d})) times.push_back(i * 0.001);
    REQUIRE(times.size() > 100);
    double lo = 1e9, hi = 0, sum = 0;
    for (std::size_t i = 1; i < times.size(); ++i) {
      const double gap = times[i] - times[i - 1];
      lo = std::min(lo, gap);
      hi = std::max(hi, gap);
      sum += gap;
    }
    CHECK(lo >= 0.2 - 1e-9);
    CHECK(hi <= 2.0 + 0.001);
    CHECK(sum / static_cast<double>(times.size() - 1) ==
          Approx(1.1).margin(0.1));  // mean of U(0.2, 2)
  }
  Bot idle(BotKind::idle, 1);
  for (int i = 0; i < 100'000; ++i) REQUIRE_FALSE(idle.poll(i * 0.001, {s, progress, d}));
}

TEST_CASE("a random member votes every action about equally often", "[sim]") {
  Scenario s;
  s.kind = "dynamic-blocked-path";
  Progress progress;
  const DroneState d = facing({0, 0}, 0.0);
  Bot bot(BotKind::random, 5);
  std::array<int, 4> counts{};
  for (int i = 0; i < 2'000'000; ++i)
    if (auto a = bot.poll(i * 0.001, {s, progress, d})) counts[agg::index(*a)] += 1;
  const int total = counts[0] + counts[1] + counts[2] + counts[3];
  for (int c : counts) CHECK(c == Approx(total / 4.0).epsilon(0.15));
}

TEST_CASE("simulated humans who leave during a long pause reach the aggregator as departures",
          "[sim]") {
  // Records every departure, and each snapshot's view of the members.
  struct Watch final : ArenaObserver {
    std::vector<Event> left;
    std::vector<VoteRecord> votes;
    std::vector<std::pair<double, agg::Snapshot>> snapshots;
    void on_event(const Event& e) override {
      if (e.kind == EventKind::member_left) left.push_back(e);
    }
    void on_vote(const VoteRecord& v) override { votes.push_back(v); }
    void on_weights(double t_s, const agg::Snapshot& s) override { snapshots.emplace_back(t_s, s); }
  } watch;
  const Scenario s = find_scenario("figure-of-eight", CROWDDRONE_CONFIG_DIR);
  SimulationSpec spec;
  spec.aggregator = "majority";
  spec.crowd = parse_crowd("human:8");
  spec.duration_s = 240;
  spec.arena.seed = 3;
  spec.arena.weights_every_s = 0.5;
  simulate(s, spec, &watch);
  REQUIRE_FALSE(watch.left.empty());

  // While a member is away (after leaving, before voting again) every snapshot
  // shows them disconnected; once they vote again, connected.
  int away_seen = 0, back_seen = 0;
  for (const Event& e : watch.left) {
    const auto member = static_cast<agg::MemberId>(e.index);
    double back_s = 1e9;  // their next vote
    for (const VoteRecord& v : watch.votes)
      if (v.member == member && v.t_s > e.t_s) {
        back_s = v.t_s;
        break;
      }
    CHECK(back_s - e.t_s > HumanModel{}.leave_after_s - 1.0);  // a long pause, not a blink
    for (const auto& [t, snap] : watch.snapshots) {
      if (t <= e.t_s) continue;
      auto m = std::find_if(snap.members.begin(), snap.members.end(),
                            [&](const agg::Snapshot::Member& x) { return x.id == member; });
      if (m == snap.members.end()) continue;  // left before ever voting
      const bool connected = m->connected;
      if (t < back_s) {
        CHECK_FALSE(connected);
        ++away_seen;
      } else {
        CHECK(connected);
        ++back_seen;
        break;
      }
    }
  }
  CHECK(away_seen > 10);
  CHECK(back_seen > 0);
}

TEST_CASE("a sybil votes backward at 9 votes/s, whatever it sees", "[sim]") {
  CHECK(parse_crowd("optimal:3,sybil:50").size() == 53);
  Scenario s;
  s.kind = "dynamic-blocked-path";
  s.interior = {-2, 42, -11, 11};
  s.start = {0, 0};
  s.goal = {40, 0};
  Progress progress;
  const DroneState ahead = facing({0, 0}, 0.0);
  Bot bot(BotKind::sybil, 7);
  int votes = 0, backward = 0;
  for (double t = 0; t < 10; t += 0.001)
    if (auto a = bot.poll(t, {s, progress, ahead})) {
      ++votes;
      backward += *a == agg::Action::backward ? 1 : 0;
    }
  CHECK(votes >= 89);
  CHECK(votes <= 91);
  CHECK(backward == votes);
  CHECK(to_string(BotKind::sybil) == "sybil");
}

namespace {

// A human member who votes often, at once, without mistakes, and never pauses.
HumanModel steady_member() {
  HumanModel m;
  m.interval_mean_s = 0.3;
  m.interval_min_s = 0.1;
  m.reaction_median_s = 0.01;
  m.reaction_sigma = 0;
  m.active_mean_s = 3600;
  m.late_join_fraction = 0;
  m.mistake_rate = 0;
  m.tolerance_spread = 0;
  m.turn_tolerance_rad = 0.4;
  return m;
}

// The votes `bot` casts from `from` to `to` seeing `o`.
std::vector<agg::Action> votes(Bot& bot, const Observation& o, double from, double to) {
  std::vector<agg::Action> out;
  for (double t = from; t < to; t += 0.001)
    if (auto a = bot.poll(t, o)) out.push_back(*a);
  return out;
}

Scenario corridor() {
  Scenario s;
  s.kind = "dynamic-blocked-path";
  s.interior = {-2, 42, -11, 11};
  s.goal = {40, 0};
  return s;
}

}  // namespace

TEST_CASE("a human member holds a turn until the error falls under its release ratio", "[sim]") {
  const Scenario s = corridor();
  const Progress progress;
  // The goal at bearing 0: a drone at yaw -e sees a heading error of e to the left.
  const Observation far{s, progress, facing({0, 0}, -1.0)};
  const Observation between{s, progress, facing({0, 0}, -0.3)};  // 0.3: under 0.4, over 0.5 x 0.4
  const Observation near{s, progress, facing({0, 0}, -0.1)};
  auto all = [](const std::vector<agg::Action>& v, agg::Action a) {
    return !v.empty() && std::all_of(v.begin(), v.end(), [a](agg::Action b) { return a == b; });
  };
  for (const double ratio : {1.0, 0.5}) {
    INFO("release ratio " << ratio);
    HumanModel m = steady_member();
    m.turn_release_ratio = ratio;
    Bot bot(BotKind::human, 3, m);
    CHECK(all(votes(bot, far, 0, 3), agg::Action::left));
    // (Each view's first 50 ms are skipped: a vote cast then was decided on
    // the view before, 10 ms earlier.)
    // At 0.3 rad: the member who holds turns goes on turning, the other goes forward.
    (void)votes(bot, between, 3, 3.05);
    CHECK(all(votes(bot, between, 3.05, 4), ratio < 1 ? agg::Action::left : agg::Action::forward));
    // Under both thresholds: forward; and then at 0.3 rad forward too (it holds nothing).
    (void)votes(bot, near, 4, 4.05);
    CHECK(all(votes(bot, near, 4.05, 5), agg::Action::forward));
    (void)votes(bot, between, 5, 5.05);
    CHECK(all(votes(bot, between, 5.05, 7), agg::Action::forward));
  }
}

TEST_CASE("a human member whose view lags decides on the drone as it was that long ago", "[sim]") {
  const Scenario s = corridor();
  const Progress progress;
  const Observation off{s, progress, facing({0, 0}, -1.0)};   // 1 rad right of the goal
  const Observation ahead{s, progress, facing({0, 0}, 0.0)};  // on course
  HumanModel m = steady_member();
  m.view_delay_s = 1.0;
  Bot lagging(BotKind::human, 3, m);
  m.view_delay_s = 0;
  Bot current(BotKind::human, 3, m);
  CHECK(lagging.view_delay_s() == 1.0);
  // Off course until 2 s, then on course; the crowd's history records it every 10 ms.
  ViewHistory history;
  std::vector<agg::Action> late, now;
  for (double t = 0; t < 3.0; t += 0.001) {
    const Observation& o = t < 2 ? off : ahead;
    history.record(t, o);
    const auto a = lagging.poll(t, o, &history);
    const auto b = current.poll(t, o, &history);
    if (t < 2.05 || t >= 2.95) continue;
    if (a) late.push_back(*a);
    if (b) now.push_back(*b);
  }
  auto all = [](const std::vector<agg::Action>& v, agg::Action a) {
    return !v.empty() && std::all_of(v.begin(), v.end(), [a](agg::Action b) { return a == b; });
  };
  // From 2 s to 3 s the lagging member still sees the drone off course and turns.
  CHECK(all(late, agg::Action::left));
  CHECK(all(now, agg::Action::forward));
  // The history: the last snapshot at or before a time, the first before any.
  REQUIRE(history.at(2.5) != nullptr);
  CHECK(history.at(2.5)->t_s <= 2.5);
  CHECK(history.at(2.5)->t_s > 2.48);
  CHECK(history.at(-1)->t_s == 0);
  CHECK(ViewHistory().at(1) == nullptr);
}

TEST_CASE("a human member with a side habit first heads for its side of a new wall", "[sim]") {
  const Scenario s = corridor();
  const Progress open;
  const DroneState d = facing({6.5, 0}, 0.0);
  // Two walls: sections at y = -3, 3, 9 (the opening to the right, y = -8.9)
  // and at -9, -3, 3 (to the left, y = 8.9).
  for (const bool opening_left : {false, true}) {
    Progress walled;
    for (double y : opening_left ? std::vector<double>{-9, -3, 3} : std::vector<double>{-3, 3, 9})
      walled.walls.push_back({{9.0, y, 1.5}, {1.6, 7.6, 3.0}});
    const agg::Action to_opening = opening_left ? agg::Action::left : agg::Action::right;
    // Without the habit: the opening at once.
    Bot plain(BotKind::human, 5, steady_member());
    (void)votes(plain, {s, open, d}, 0, 2.05);
    CHECK(votes(plain, {s, walled, d}, 2.05, 3).front() == to_opening);
    for (const bool left : {false, true}) {
      INFO("opening " << (opening_left ? "left" : "right") << ", member's side "
                      << (left ? "left" : "right"));
      HumanModel m = steady_member();
      m.wall_side_habit = 1;
      m.left_share = left ? 1 : 0;
      m.wall_search_mean_s = 4.0;
      Bot bot(BotKind::human, 5, m);
      const auto before = votes(bot, {s, open, d}, 0, 2);
      REQUIRE(!before.empty());
      CHECK(before.back() == agg::Action::forward);
      (void)votes(bot, {s, walled, d}, 2, 2.05);
      const std::vector<agg::Action> after = votes(bot, {s, walled, d}, 2.05, 30);
      REQUIRE(after.size() >= 10);
      // Its side first (the opening's way, when that is its side), the opening in the end.
      CHECK(after.front() == (left ? agg::Action::left : agg::Action::right));
      CHECK(after.back() == to_opening);
    }
  }
  // No side target where no wall is ahead.
  Progress walled;
  for (double y : {-3.0, 3.0, 9.0}) walled.walls.push_back({{9.0, y, 1.5}, {1.6, 7.6, 3.0}});
  CHECK_FALSE(s.rules().side_target(s, walled, {12.0, -8.9}, true, 1.5).has_value());
  CHECK(s.rules().side_target(s, walled, d.position_m.xy(), true, 1.5)->y > 0);
}

TEST_CASE("members whose aim differs disagree: each steers for its own line beside the path",
          "[sim]") {
  const Scenario s = corridor();
  const Progress progress;
  const Observation on_course{s, progress, facing({0, 0}, 0.0)};  // the goal dead ahead
  // Each of 40 members' votes from 1 s to 4 s on course: all one way, or mixed.
  struct Tally {
    int left = 0, right = 0, forward = 0, mixed = 0;
  };
  auto tally = [&](const HumanModel& m) {
    Tally out;
    for (std::uint64_t seed = 1; seed <= 40; ++seed) {
      Bot bot(BotKind::human, seed, m);
      (void)votes(bot, on_course, 0, 1);
      const std::vector<agg::Action> v = votes(bot, on_course, 1, 4);
      REQUIRE(!v.empty());
      if (std::any_of(v.begin(), v.end(), [&](agg::Action a) { return a != v.front(); }))
        ++out.mixed;
      else if (v.front() == agg::Action::left)
        ++out.left;
      else if (v.front() == agg::Action::right)
        ++out.right;
      else
        ++out.forward;
    }
    return out;
  };
  HumanModel m = steady_member();
  const Tally same = tally(m);  // no offset: everyone on course goes forward
  CHECK(same.forward == 40);
  // An offset of sd 2 m, 1.5 m ahead: a member offset by more than 1.5 x
  // tan(0.4) = 0.63 m turns towards its own line, and keeps to it.
  m.aim_offset_m = 2;
  const Tally apart = tally(m);
  CHECK(apart.mixed == 0);
  CHECK(apart.left >= 8);
  CHECK(apart.right >= 8);
  CHECK(apart.forward >= 4);
  CHECK(apart.left + apart.right >= 20);  // P(|N(0, 2)| > 0.63) = 0.75
  // Aiming 10 m ahead, the same offsets are a smaller angle: fewer turn
  // (|offset| > 4.2 m: 4% of members).
  m.lookahead_m = 10;
  const Tally far = tally(m);
  CHECK(far.left + far.right <= 5);
}

TEST_CASE("how far ahead a member aims, and members who differ in it", "[sim]") {
  // In the figure-of-eight, 1 m to the left of the leg into the first ring, a
  // tenth of the way along it, facing along it: the point L ahead on the leg
  // is atan(1 / L) to the right, a turn for L = 1.5 m (0.59 rad over the
  // tolerance of 0.4); from L = 2.4 m on it is under it (past the ring, 3.1 m
  // on, the point stays at the ring: 0.31 rad).
  const Scenario s = find_scenario("figure-of-eight", CROWDDRONE_CONFIG_DIR);
  const Progress progress;
  const Vec2 a = s.rings[static_cast<std::size_t>(s.path.back())].centre.xy();
  const Vec2 b = s.rings[static_cast<std::size_t>(s.path.front())].centre.xy();
  const double length = std::hypot(b.x - a.x, b.y - a.y);
  const Vec2 d{(b.x - a.x) / length, (b.y - a.y) / length};
  const Vec2 at = a + 0.1 * (b - a) + Vec2{-d.y, d.x};
  const Observation beside{s, progress, facing(at, std::atan2(d.y, d.x))};
  auto turning = [&](const HumanModel& m) {  // of 40 members, those who vote right
    int n = 0;
    for (std::uint64_t seed = 1; seed <= 40; ++seed) {
      Bot bot(BotKind::human, seed, m);
      const std::vector<agg::Action> v = votes(bot, beside, 0.5, 3);
      REQUIRE(!v.empty());
      n += std::all_of(v.begin(), v.end(), [](agg::Action x) { return x == agg::Action::right; });
    }
    return n;
  };
  HumanModel m = steady_member();
  CHECK(turning(m) == 40);
  m.lookahead_m = 10;
  CHECK(turning(m) == 0);
  // Each member its own: factors over 2.4 / 1.5 = 1.6 (a third of them, for
  // a log-sd of 1) go straight, the others turn.
  m.lookahead_m = 1.5;
  m.lookahead_spread = 1;
  const int some = turning(m);
  CHECK(some >= 15);
  CHECK(some <= 35);
}
