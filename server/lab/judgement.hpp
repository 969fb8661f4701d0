// How members judge (sim::human_judgement, away from walls) with the noise
// they judge with, fitted by maximum likelihood to their votes: the hold of
// a turn (turn_release_ratio, release_spread) together with the reaction,
// the tolerance and the mistakes it must be told apart from.
//
// A vote cast at t was decided on the heading error e to the pursuit target
// seen a reaction r before, log r ~ N(log median, sigma^2) (sigma: each
// vote's draw and the members' spread together), at most 5 s: forward when
// |e| is within the member's threshold, else a turn toward e. The threshold
// is the member's tolerance, log-normal of median T and log-sd s_T, or, when
// the last vote it pressed before it looked was a turn to e's side (it holds
// the turn), rho times that, of log-sd sqrt(s_T^2 + s_rho^2) (the member's
// ratio log-normal of median rho and log-sd s_rho; the model's cap of a
// member's ratio at 1 is left out). A vote is a random action, each of the
// four alike, with probability m:
//   P(vote) = m / 4 + (1 - m) E_r[P(judgement(e(t - r), last) = vote)],
// the expectation over r a mean over 16 quantiles of its law, the one over
// the threshold its normal CDF on the log scale.
//
// Votes are taken as independent given what they saw and the votes before,
// though a member's own values make its votes alike (a composite
// likelihood): the intervals are the sandwich's with members as the
// clusters (likelihood.hpp). A member with a low tolerance turns more often,
// so its last vote being a turn says its tolerance is low, which the
// composite likelihood, drawing the tolerance afresh, reads as a hold: with
// members' tolerances spread by a log-sd of 0.3 and no hold the fitted
// ratio is 0.85 to 0.91 (tests/lab/calibration_test.cpp, "no side habit").
#pragma once

#include <cstddef>
#include <optional>
#include <span>
#include <vector>

#include "aggregators/action.hpp"
#include "server/lab/fitting.hpp"

namespace crowddrone::server::fit {

/// One vote and what its run showed: the signed heading error to the pursuit
/// target every `dt_s` from the run's start; and its member's votes, this
/// one the `index`-th (the last one pressed before it looked is the hold's).
struct JudgedVote {
  std::span<const double> seen;
  double dt_s;
  std::span<const double> times;  ///< the member's votes, in time order
  std::span<const agg::Action> actions;
  std::size_t index;
  std::size_t member;  ///< 0 .. members - 1
  /// How old the picture the member looked at was (its video lag): the
  /// member saw the error at t - reaction - view_delay_s.
  double view_delay_s = 0;
  double t_s() const { return times[index]; }
  agg::Action vote() const { return actions[index]; }
};

struct Judgement {
  Estimate reaction_median_s, reaction_sigma;
  Estimate tolerance_rad, tolerance_spread;
  Estimate release_ratio, release_spread;
  Estimate mistake_rate;
  double log_likelihood = 0;
  long votes = 0, members = 0;
  long held = 0;  ///< votes after a turn vote, where a hold could show
};

/// Fits the judgement to `votes` of `members` members, the search starting
/// from the reaction and tolerance given. Throws std::invalid_argument for
/// fewer than 100 votes or fewer than 20 after a turn vote.
Judgement fit_judgement(std::span<const JudgedVote> votes, std::size_t members,
                        double start_reaction_s, double start_tolerance_rad);

}  // namespace crowddrone::server::fit
