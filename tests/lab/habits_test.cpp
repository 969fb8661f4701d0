// The wall-side habit's likelihood (server/lab/habits.hpp) recovers the
// parameters of decisions drawn from the process it describes: members with
// a side, walls whose opening is on one side, a search of exponential length
// and random actions flipping a decision.
#include <catch2/catch.hpp>
#include <random>

#include "server/lab/habits.hpp"

using namespace crowddrone::server::fit;

namespace {

struct Truth {
  double habit, left_share, search_mean_s, flip;
};

// `members` members, five walls each, a decision every 0.9 s on average for 15 s.
std::vector<std::vector<WallDecisions>> draw(const Truth& t, int members, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<> u(0, 1);
  std::exponential_distribution<> gap(1 / 0.9), search(1 / t.search_mean_s);
  std::vector<std::vector<WallDecisions>> out(static_cast<std::size_t>(members));
  for (auto& walls : out) {
    const bool left = u(rng) < t.left_share;
    for (int w = 0; w < 5; ++w) {
      const bool opening_left = u(rng) < 0.5;
      const bool habit = u(rng) < t.habit;
      const double s = search(rng);
      // The side away from the opening disagrees with it; the opening's
      // side agrees. A vote is the away side's or the opening's.
      WallDecisions d;
      std::vector<SideDecision>& away = opening_left ? d.as_right : d.as_left;
      std::vector<SideDecision>& along = opening_left ? d.as_left : d.as_right;
      for (double a = gap(rng); a < 15; a += gap(rng)) {
        const bool side_regime = habit && left != opening_left && a < s;
        const bool flipped = u(rng) < t.flip;
        const bool away_vote = side_regime != flipped;
        away.push_back({a, away_vote, !away_vote});
        along.push_back({a, !away_vote, !away_vote});
      }
      walls.push_back(std::move(d));
    }
  }
  return out;
}

}  // namespace

TEST_CASE("the wall-side likelihood recovers its parameters", "[calibrate]") {
  // Six samples of 400 members: the estimates' mean is near the truth, and
  // most 95% intervals hold it.
  const Truth truth{0.6, 0.7, 2.5, 0.04};
  double habit = 0, left = 0, search = 0;
  int held = 0;
  for (std::uint64_t seed = 1; seed <= 6; ++seed) {
    const SideHabit fit = fit_side_habit(draw(truth, 400, seed));
    INFO("seed " << seed << ": habit " << fit.habit.value << " [" << fit.habit.lo << ", "
                 << fit.habit.hi << "], left " << fit.left_share.value << " [" << fit.left_share.lo
                 << ", " << fit.left_share.hi << "], search " << fit.search_mean_s.value << " ["
                 << fit.search_mean_s.lo << ", " << fit.search_mean_s.hi << "]");
    CHECK(fit.members == 400);
    CHECK(fit.walls == 2000);
    CHECK(fit.habit.hi - fit.habit.lo < 0.2);
    CHECK(fit.flip.value == Approx(truth.flip).margin(0.01));
    habit += fit.habit.value / 6;
    left += fit.left_share.value / 6;
    search += fit.search_mean_s.value / 6;
    held += (fit.habit.lo < 0.6 && fit.habit.hi > 0.6 && fit.search_mean_s.lo < 2.5 &&
             fit.search_mean_s.hi > 2.5)
                ? 1
                : 0;
  }
  CHECK(habit == Approx(0.6).margin(0.03));
  CHECK(left == Approx(0.7).margin(0.04));
  CHECK(search == Approx(2.5).epsilon(0.08));
  CHECK(held >= 4);
}

TEST_CASE("the wall-side likelihood finds no habit where there is none", "[calibrate]") {
  // (Under 0.1, h's interval is its profile likelihood's: not the whole range.)
  for (std::uint64_t seed = 1; seed <= 4; ++seed) {
    const SideHabit fit = fit_side_habit(draw({0, 0.5, 2.5, 0.04}, 400, seed));
    INFO("seed " << seed << ": habit " << fit.habit.value << " [" << fit.habit.lo << ", "
                 << fit.habit.hi << "]");
    CHECK(fit.habit.value < 0.08);
    CHECK(fit.habit.lo < 0.01);
    CHECK(fit.habit.hi < 0.3);
    CHECK(fit.flip.value == Approx(0.04).margin(0.01));
  }
  CHECK_THROWS_WITH(fit_side_habit({}), Catch::Contains("at least 10"));
}
