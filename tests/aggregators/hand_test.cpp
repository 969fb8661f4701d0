// Hand-worked cases for each aggregator: the numbers in the comments are
// computed by hand from the paper's equations and DESIGN.md's contract.
#include <catch2/catch.hpp>

#include "aggregators/borda.hpp"
#include "aggregators/kemeny.hpp"
#include "aggregators/majority.hpp"

using namespace crowddrone::agg;

namespace {

struct Collect final : DecisionSink {
  struct Item {
    double t_s;
    Decision d;
  };
  std::vector<Item> out;
  void decide(double t_s, Decision d) override { out.push_back({t_s, d}); }
  Decision last() const { return out.back().d; }
};

constexpr Action F = Action::forward, B = Action::backward, L = Action::left, R = Action::right;

std::array<double, 4> tallies(double f, double b, double l, double r) { return {f, b, l, r}; }

// Runs votes {t, member, action} through a fresh aggregator.
struct V {
  double t;
  MemberId m;
  Action a;
};
Collect run(Aggregator& agg, std::initializer_list<V> votes) {
  Collect c;
  for (const V& v : votes) agg.vote(v.t, v.m, v.a, c);
  return c;
}

double weight_of(const Aggregator& agg, MemberId id) {
  for (const auto& m : agg.snapshot().members)
    if (m.id == id) return m.weight;
  FAIL("member not in snapshot");
  return 0;
}

}  // namespace

TEST_CASE("Eq. 8: a single vote ranks its own motion first", "[aggregators][borda]") {
  // forward: linear <3,2,1> -> forward; angular <1,2,1> -> none.
  CHECK(borda_winner(tallies(1, 0, 0, 0)) == Decision{1, 0});
  CHECK(borda_winner(tallies(0, 1, 0, 0)) == Decision{-1, 0});
  CHECK(borda_winner(tallies(0, 0, 1, 0)) == Decision{0, 1});
  CHECK(borda_winner(tallies(0, 0, 0, 1)) == Decision{0, -1});
}

TEST_CASE("Borda: sums of the rankings and the tie rules", "[aggregators][borda]") {
  // 3 forward + 2 left: linear 11 / 10 / 5 -> forward; angular 9 / 10 / 5 -> none.
  CHECK(borda_winner(tallies(3, 0, 2, 0)) == Decision{1, 0});
  // 2 forward + 2 left: linear 8 / 8 / 4 and angular 8 / 8 / 4: a motion tied
  // with none wins in both components, so the drone moves and turns at once.
  CHECK(borda_winner(tallies(2, 0, 2, 0)) == Decision{1, 1});
  CHECK(borda_winner(tallies(0, 2, 0, 2)) == Decision{-1, -1});
  // 1 forward + 1 backward: linear 4 / 4 / 4, both opposite motions best -> 0.
  CHECK(borda_winner(tallies(1, 1, 0, 0)) == Decision{0, 0});
  // 1 left + 1 right + 1 forward: linear 5 / 6 / 3 and angular 5 / 6 / 5 -> none.
  CHECK(borda_winner(tallies(1, 0, 1, 1)) == Decision{0, 0});
  // 2 forward + 1 backward: linear 7 / 6 / 5 -> forward.
  CHECK(borda_winner(tallies(2, 1, 0, 0)) == Decision{1, 0});
  // Weighted sums within 1e-9 relative are ties: 0.1+0.2 vs 0.3.
  CHECK(borda_winner(tallies(0.1 + 0.2, 0, 0.3, 0)) == Decision{1, 1});
}

TEST_CASE("Borda over the window: votes at exactly t - d have left it", "[aggregators][borda]") {
  auto out = make_aggregator("borda");
  Collect c = run(*out, {{0.5, 0, F}, {2.5, 1, L}});
  CHECK(c.last() == Decision{0, 1});  // only the left vote is in (0.5, 2.5]
  auto in = make_aggregator("borda");
  c = run(*in, {{0.5000001, 0, F}, {2.5, 1, L}});
  CHECK(c.last() == Decision{1, 1});  // both count: 4 / 4 / 2 and 4 / 4 / 2
  // A member's newer vote replaces their older one.
  auto again = make_aggregator("borda");
  c = run(*again, {{0.1, 0, F}, {0.2, 0, B}});
  CHECK(c.last() == Decision{-1, 0});
}

TEST_CASE("Majority: tie rules", "[aggregators][majority]") {
  // Equal weights (w0) in the first window.
  CHECK(majority_winner(tallies(0.5, 0, 0.5, 0), L) == L);  // the counted vote is among the best
  CHECK(majority_winner(tallies(0.5, 0, 0.5, 0), F) == F);
  // The counted vote is not among the best: forward, left, right, backward.
  CHECK(majority_winner(tallies(1.0, 0, 1.0, 0.5), R) == F);
  CHECK(majority_winner(tallies(0, 0.5, 1.0, 1.0), B) == L);
  CHECK(majority_winner(tallies(0.5, 1.0, 0, 1.0), F) == R);
  CHECK(majority_winner(tallies(0, 1.0, 0, 0.5), R) == B);

  auto agg = make_aggregator("majority");
  Collect c = run(*agg, {{0.1, 0, F}, {0.2, 1, L}, {0.3, 2, R}, {0.4, 3, R}});
  REQUIRE(c.out.size() == 4);
  CHECK(c.out[0].d == Decision{1, 0});
  CHECK(c.out[1].d == Decision{0, 1});   // 0.5 vs 0.5: the counted vote
  CHECK(c.out[2].d == Decision{0, -1});  // three-way tie: the counted vote
  CHECK(c.out[3].d == Decision{0, -1});  // right 1.0 beats 0.5
}

TEST_CASE("Majority: a boundary is applied before a vote at the same time",
          "[aggregators][majority]") {
  // A votes forward at 1.0. At T = 2 the window (0, 2] holds only A's vote, so
  // w_A = 0.94 * 0.5 + 0.06 * 1/1 = 0.53; B's vote at 2.0 is counted after it
  // with w0 = 0.5: forward 0.53 beats backward 0.5. (Had B's vote been in the
  // boundary, w_A would be 0.5 and the tie would go to B's backward.)
  auto agg = make_aggregator("majority");
  Collect c = run(*agg, {{1.0, 0, F}, {2.0, 1, B}});
  CHECK(weight_of(*agg, 0) == Approx(0.53).epsilon(1e-12));
  CHECK(weight_of(*agg, 1) == Approx(0.5).epsilon(1e-12));
  CHECK(c.last() == Decision{1, 0});
}

TEST_CASE("Majority: a member who keeps disagreeing ends with a lower weight",
          "[aggregators][majority]") {
  // Members 0-2 vote forward, member 3 backward, every 0.5 s for 60 s. Eq. 6
  // moves the agreeing members towards 3/4 and the disagreeing one towards 1/4.
  for (const char* name : {"majority", "weighted-borda"}) {
    auto agg = make_aggregator(name);
    Collect c;
    for (int k = 1; k <= 120; ++k)
      for (MemberId m = 0; m < 4; ++m) agg->vote(k * 0.5 - 0.01 * m, m, m == 3 ? B : F, c);
    // After the first boundary (T = 2): 0.94 * 0.5 + 0.06 * 3/4 = 0.515 and 0.485.
    const double agree = weight_of(*agg, 0), disagree = weight_of(*agg, 3);
    INFO(name);
    CHECK(weight_of(*agg, 1) == Approx(agree));
    CHECK(disagree < agree);
    // 30 boundaries (T = 2 ... 60; the one at 60 comes before the vote at 60):
    // w = 3/4 - (3/4 - 1/2) * 0.94^30, and 1/4 + 1/4 * 0.94^30.
    const double decay = std::pow(0.94, 30);
    CHECK(agree == Approx(0.75 - 0.25 * decay).epsilon(1e-9));
    CHECK(disagree == Approx(0.25 + 0.25 * decay).epsilon(1e-9));
  }
  auto agg = make_aggregator("majority");
  Collect c = run(*agg, {{1.0, 0, F}, {1.1, 1, F}, {1.2, 2, F}, {1.3, 3, B}, {2.0, 0, F}});
  CHECK(weight_of(*agg, 0) == Approx(0.515).epsilon(1e-12));
  CHECK(weight_of(*agg, 3) == Approx(0.485).epsilon(1e-12));
}

TEST_CASE("Weighted Borda listens less to a member who kept disagreeing", "[aggregators][borda]") {
  // 20 s of members 0-2 voting forward and member 3 backward, then only
  // members 0 and 3 vote. With weights ~0.75 and ~0.25, forward scores
  // 3*0.75 + 0.25 = 2.5 against none 2.0: forward. Unweighted, 4 / 4 / 4: divided.
  auto weighted = make_aggregator("weighted-borda");
  auto plain = make_aggregator("borda");
  Collect cw, cp;
  for (int k = 1; k <= 40; ++k)
    for (MemberId m = 0; m < 4; ++m)
      for (Aggregator* a : {weighted.get(), plain.get()})
        a->vote(k * 0.5 - 0.01 * m, m, m == 3 ? B : F, a == plain.get() ? cp : cw);
  for (Aggregator* a : {weighted.get(), plain.get()}) {
    Collect& c = a == plain.get() ? cp : cw;
    a->vote(23.0, 0, F, c);
    a->vote(23.1, 3, B, c);
  }
  CHECK(cw.last() == Decision{1, 0});
  CHECK(cp.last() == Decision{0, 0});
}

TEST_CASE("Mob: every vote is immediately the decision", "[aggregators][mob]") {
  auto agg = make_aggregator("mob");
  Collect c = run(*agg, {{0.0, 0, F}, {0.0, 1, B}, {0.3, 0, L}, {5.0, 2, R}});
  REQUIRE(c.out.size() == 4);
  CHECK(c.out[0].d == Decision{1, 0});
  CHECK(c.out[1].d == Decision{-1, 0});
  CHECK(c.out[2].d == Decision{0, 1});
  CHECK(c.out[3].t_s == 5.0);
  CHECK(c.out[3].d == Decision{0, -1});
}

TEST_CASE("Leader: no decision before the first election, then only the leader's votes",
          "[aggregators][leader]") {
  auto agg = make_aggregator("leader");
  Collect c = run(*agg, {{0.5, 0, F}, {0.6, 1, F}, {1.9, 1, L}});
  CHECK(c.out.empty());
  CHECK_FALSE(agg->snapshot().leader.has_value());
  // T = 2: member 0's unit vector is (1,0,0,0), member 1's (1,0,1,0)/sqrt2; the
  // crowd vector (1.707, 0, 0.707, 0)/1.848 bisects them, so both agree 0.924
  // and the tie goes to the earliest voter, member 0.
  agg->vote(2.5, 1, R, c);  // the election at 2 happens first
  REQUIRE(agg->snapshot().leader == MemberId{0});
  REQUIRE(c.out.size() == 1);
  CHECK(c.out[0].t_s == 2.0);  // the new leader's latest vote, decided at T
  CHECK(c.out[0].d == Decision{1, 0});
  agg->vote(2.6, 0, L, c);  // the leader's vote is the decision
  REQUIRE(c.out.size() == 2);
  CHECK(c.out[1].d == Decision{0, 1});
}

TEST_CASE("Leader: a leader who stops voting loses control to an active agreeing member",
          "[aggregators][leader]") {
  // Figure 4a's story. Members 0, 1, 2 vote forward every 0.5 s; member 0 votes
  // first in each round and stops after t = 3.6.
  auto agg = make_aggregator("leader");
  Collect c;
  for (int k = 0; k < 16; ++k) {
    const double t = 0.1 + 0.5 * k;
    if (t < 4.0) agg->vote(t, 0, F, c);
    agg->vote(t + 0.01, 1, F, c);
    agg->vote(t + 0.02, 2, F, c);
  }
  // T = 2 and T = 4: everyone agrees fully; all weights equal, member 0 (earliest) leads:
  // 0.94 * 0.5 + 0.06 = 0.53, then 0.94 * 0.53 + 0.06 = 0.5582.
  // T = 6: member 0 has no vote in (4, 6]: 0.94 * 0.5582 = 0.524708;
  // members 1 and 2: 0.94 * 0.5582 + 0.06 = 0.584708. Member 1 (earlier) takes over.
  auto s = agg->snapshot();
  REQUIRE(s.leader == MemberId{1});
  CHECK(s.members[0].weight == Approx(0.94 * 0.5582).epsilon(1e-12));
  CHECK(s.members[1].weight == Approx(0.94 * 0.5582 + 0.06).epsilon(1e-12));
  // Decisions: at T = 2 (member 0 elected), member 0's votes until 3.6, at T = 6
  // (member 1 elected), then member 1's votes.
  REQUIRE_FALSE(c.out.empty());
  CHECK(c.out.front().t_s == 2.0);
  bool handover = false;
  for (const auto& d : c.out) handover = handover || d.t_s == 6.0;
  CHECK(handover);
  CHECK(c.out.back().t_s == Approx(0.1 + 0.5 * 15 + 0.01));
}

TEST_CASE("Leader: a leader who disconnects loses control at once", "[aggregators][leader]") {
  auto agg = make_aggregator("leader");
  Collect c = run(*agg, {{0.5, 0, F}, {0.6, 1, L}, {2.1, 0, F}});
  REQUIRE(agg->snapshot().leader == MemberId{0});
  agg->leave(2.2, 0, c);
  CHECK_FALSE(agg->snapshot().leader.has_value());
  const std::size_t before = c.out.size();
  agg->vote(2.3, 1, L, c);  // no leader until the next election
  CHECK(c.out.size() == before);
  agg->vote(4.1, 1, L, c);  // T = 4 elects member 1
  CHECK(agg->snapshot().leader == MemberId{1});
}

TEST_CASE("make_aggregator: names and parameters", "[aggregators]") {
  for (std::string_view n : aggregator_names()) CHECK(make_aggregator(n)->name() == n);
  CHECK_THROWS_WITH(make_aggregator("copeland"),
                    Catch::Contains("mob, leader, majority, borda, weighted-borda, kemeny"));
  CHECK_THROWS_WITH(make_aggregator("mob", Params{0.0, 0.94, 0.5}), Catch::Contains("window"));
  CHECK_THROWS_WITH(make_aggregator("mob", Params{2.0, 1.5, 0.5}), Catch::Contains("alpha"));
  CHECK_THROWS_WITH(make_aggregator("mob", Params{2.0, 0.9, -1}), Catch::Contains("w0"));
}

TEST_CASE("Kemeny: the original code's rank tables and tie rules", "[aggregators][kemeny]") {
  // A single forward vote: linear <0, .9, 2> is itself a strict ranking
  // (distance 0) -> forward. Angular <2, 1.9, 2>: (1,0,2) and (2,0,1) are at
  // distance 0, both put none first -> no turn.
  CHECK(kemeny_winner({1, 0, 0, 0}) == Decision{1, 0});
  CHECK(kemeny_winner({0, 1, 0, 0}) == Decision{-1, 0});
  CHECK(kemeny_winner({0, 0, 1, 0}) == Decision{0, 1});
  CHECK(kemeny_winner({0, 0, 0, 1}) == Decision{0, -1});
  // Nobody voting: no motion (the original publishes no component).
  CHECK(kemeny_winner({0, 0, 0, 0}) == Decision{0, 0});
  // 1 forward + 1 left, linear: (0,1,2) costs 0 + 1 = 1 and (1,0,2) costs
  // 1 + 0 = 1; both have a largest single distance of 1; the largest rank of
  // the top candidate is 2 for forward (the left voter's 2) and 1.9 for none
  // -> none. The same holds for the angular component: the drone hovers,
  // where Borda would move and turn at once.
  CHECK(kemeny_winner({1, 0, 1, 0}) == Decision{0, 0});
  // 2 forward + 1 left: linear (0,1,2) costs 1, (1,0,2) costs 2 -> forward;
  // angular (1,0,2) costs 1 + 0, (0,1,2) costs 0 + 2 -> none.
  CHECK(kemeny_winner({2, 0, 1, 0}) == Decision{1, 0});
  // 1 forward + 1 backward: every permutation costs 3 in all (its inversions
  // plus 3 minus them); the largest single distance is 2 for (0,2,1), (1,0,2),
  // (1,2,0) and (2,0,1); of their top candidates, none has the lowest largest
  // rank (0.9 against 2) -> none. Angular: both rank none first.
  CHECK(kemeny_winner({1, 1, 0, 0}) == Decision{0, 0});
  // n forward + m backward costs n * inversions + m * (3 - inversions): the
  // majority's own ranking wins.
  CHECK(kemeny_component(2, 1, 0) == 1);
  CHECK(kemeny_component(1, 2, 0) == -1);
  // 3 forward, 1 backward, 5 turning: (1,0,2) costs 3 + 2 + 0 = 5 against
  // (0,1,2)'s 0 + 3 + 5 = 8 -> none: members who turn hold the motion back.
  CHECK(kemeny_component(3, 1, 5) == 0);
  CHECK(kemeny_component(3, 0, 1) == 1);  // (0,1,2): 0 + 1 against (1,0,2): 3 + 0
}

TEST_CASE("Kemeny decides at every vote, over each member's latest vote in the window",
          "[aggregators][kemeny]") {
  RealTimeKemeny k({.window_s = 2.0});
  // Member 0 forward twice (one latest vote), member 1 left: 1 forward + 1 left -> hover.
  Collect c = run(k, {{0.1, 0, F}, {0.2, 0, F}, {0.3, 1, L}});
  REQUIRE(c.out.size() == 3);
  CHECK(c.out[0].d == Decision{1, 0});
  CHECK(c.out[2].d == Decision{0, 0});
  // At 2.25 member 0's vote (0.2) has left the window: only member 1's left at
  // 0.3 and member 2's left count -> turn left.
  k.vote(2.25, 2, L, c);
  CHECK(c.last() == Decision{0, 1});
  CHECK(k.snapshot().counts == std::array<int, 4>{0, 0, 2, 0});
  // A member who leaves stops counting.
  k.leave(2.26, 1, c);
  k.vote(2.27, 3, R, c);  // 1 left + 1 right: none first in the angular ranking
  CHECK(c.last() == Decision{0, 0});
}
