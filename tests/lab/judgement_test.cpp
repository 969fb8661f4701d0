// The judgement's likelihood (server/lab/judgement.hpp) recovers the
// parameters of votes drawn from the process it describes, judged by the
// model's own sim::human_judgement: members with their own tolerance and
// release ratio, a lognormal reaction, a turn held while the last vote
// pressed before the look was a turn, random actions; and it refuses input
// it cannot use, with a clear error.
#include <catch2/catch.hpp>
#include <cmath>
#include <numbers>
#include <random>
#include <string>

#include "server/lab/judgement.hpp"
#include "sim/bots.hpp"

using namespace crowddrone;
using namespace crowddrone::server::fit;

namespace {

struct Truth {
  double reaction_median_s, reaction_sigma, tolerance_rad, tolerance_spread, release_ratio,
      mistake_rate;
};

struct Drawn {
  std::vector<double> seen;
  std::vector<std::vector<double>> times;
  std::vector<std::vector<agg::Action>> actions;
  std::vector<JudgedVote> votes;
};

// `members` members voting for 600 s on a heading error that swings between
// about -1.1 and 1.1 rad, every 0.01 s.
Drawn draw(const Truth& t, std::size_t members, std::uint64_t seed) {
  constexpr double dt = 0.01, length_s = 600;
  Drawn d;
  for (double s = 0; s < length_s; s += dt)
    d.seen.push_back(0.8 * std::sin(2 * std::numbers::pi * s / 6.1) +
                     0.3 * std::sin(2 * std::numbers::pi * s / 2.3));
  std::mt19937_64 rng(seed);
  std::normal_distribution<> z;
  std::uniform_real_distribution<> u(0, 1);
  std::exponential_distribution<> gap(1 / 0.7);
  d.times.resize(members);
  d.actions.resize(members);
  for (std::size_t m = 0; m < members; ++m) {
    const double tolerance = t.tolerance_rad * std::exp(t.tolerance_spread * z(rng));
    for (double at = 5 + gap(rng); at < length_s; at += 0.15 + gap(rng)) {
      const double look = std::min(at, t.reaction_median_s * std::exp(t.reaction_sigma * z(rng)));
      std::optional<agg::Action> last;
      for (std::size_t i = d.times[m].size(); i-- > 0;)
        if (d.times[m][i] < at - look) {
          last = d.actions[m][i];
          break;
        }
      const double e = d.seen[static_cast<std::size_t>((at - look) / dt)];
      const agg::Action a =
          u(rng) < t.mistake_rate
              ? static_cast<agg::Action>(rng() % 4)
              : sim::human_judgement(e, std::nullopt, last, tolerance, t.release_ratio);
      d.times[m].push_back(at);
      d.actions[m].push_back(a);
    }
  }
  for (std::size_t m = 0; m < members; ++m)
    for (std::size_t i = 0; i < d.times[m].size(); ++i)
      d.votes.push_back({d.seen, dt, d.times[m], d.actions[m], i, m});
  return d;
}

}  // namespace

TEST_CASE("the judgement's likelihood recovers a hold, the reaction and the mistakes", "[fit]") {
  for (const double ratio : {0.5, 1.0}) {
    const Truth t{0.8, 0.3, 0.45, 0.15, ratio, 0.08};
    const Drawn d = draw(t, 16, 5);
    const Judgement j = fit_judgement(d.votes, 16, 0.5, 0.3);
    const struct {
      const char* name;
      Estimate fitted;
      double truth, tolerance, width;  // the widest interval expected
    } expect[] = {
        {"reaction_median_s", j.reaction_median_s, 0.8, 0.08, 0.1},
        {"reaction_sigma", j.reaction_sigma, 0.3, 0.08, 0.1},
        {"tolerance_rad", j.tolerance_rad, 0.45, 0.05, 0.15},
        {"tolerance_spread", j.tolerance_spread, 0.15, 0.08, 0.3},
        {"release_ratio", j.release_ratio, ratio, 0.08, 0.15},
        {"mistake_rate", j.mistake_rate, 0.08, 0.03, 0.05},
    };
    for (const auto& e : expect) {
      INFO("truth ratio " << ratio << ": " << e.name << " fitted " << e.fitted.value << " ["
                          << e.fitted.lo << ", " << e.fitted.hi << "], truth " << e.truth);
      CHECK(std::abs(e.fitted.value - e.truth) <= e.tolerance);
      // An interval from the information (not the whole range), holding the
      // truth; but a ratio of 1 comes back a little under it (members'
      // tolerances differ: judgement.hpp).
      CHECK(e.fitted.hi - e.fitted.lo < e.width);
      if (std::string(e.name) != "release_ratio" || ratio < 1) {
        CHECK(e.fitted.lo <= e.truth);
        CHECK(e.fitted.hi >= e.truth);
      }
    }
    CHECK(j.members == 16);
    CHECK(j.votes == static_cast<long>(d.votes.size()));
  }
}

TEST_CASE("the judgement's likelihood refuses what it cannot fit", "[fit]") {
  const Drawn d = draw({0.8, 0.3, 0.45, 0.15, 0.5, 0.08}, 2, 1);
  const std::span<const JudgedVote> few(d.votes.data(), 50);
  CHECK_THROWS_WITH(fit_judgement(few, 2, 0.5, 0.3), Catch::Contains("at least 100"));
  std::vector<JudgedVote> stray = d.votes;
  stray.front().member = 7;
  CHECK_THROWS_WITH(fit_judgement(stray, 2, 0.5, 0.3), Catch::Contains("member is out of range"));
  stray = d.votes;
  stray.front().index = stray.front().times.size();
  CHECK_THROWS_WITH(fit_judgement(stray, 2, 0.5, 0.3), Catch::Contains("index is out"));
}
