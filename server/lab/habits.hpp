// The wall-side habit of the crowd model (sim/crowd_model.hpp: a member has
// a side, and when a wall appears it first heads for that side with
// probability `wall_side_habit`, for an exponential time of mean
// `wall_search_mean_s`, then for the opening), fitted by maximum likelihood
// to what members voted after walls appeared.
//
// The data are, for each member and each wall it voted after, the member's
// informative decisions: those where heading for the opening and heading
// for a side call for different votes, and the member cast one of them.
// Each is kept twice, as if the member's side were the left and as if it
// were the right (the side is not seen, so it is summed over, with prior
// `left_share`), with whether the vote is that side's and the opening's. A
// decision of the side regime casts the side's vote, one of the opening's
// regime the opening's, except for random actions: each decision is not its
// regime's with probability `flip`, fitted too (a random action that is
// neither vote is not kept, so this is not the model's mistake rate).
//
// For a member of side s, a wall's decisions at times a_1 < ... < a_n after
// its appearance have the probability
//   (1 - h) G + h sum_j (e^(-a_j / mu) - e^(-a_(j+1) / mu)) S_(<=j) G_(>j)
// (a_0 = 0, a_(n+1) = infinity; G the decisions' probability in the opening's
// regime, S in the side's): the search ended between the j-th and the
// (j+1)-th decision. A member's walls are independent given its side:
//   L_member = l prod_w P_w(left) + (1 - l) prod_w P_w(right).
// The four parameters maximise the sum of log L_member; their intervals are
// Wald intervals on the logit (h, l, 2 flip) and log (mu) scales from the
// observed information, but h's, when h is under 0.1, is the profile
// likelihood's; under 0.005 the fit finds no habit (h = 0, and l and mu not
// known).
#pragma once

#include <vector>

#include "server/lab/fitting.hpp"

namespace crowddrone::server::fit {

/// One informative decision: its time after the wall appeared, and whether
/// the vote was the one the side supposed calls for, and the one the opening
/// calls for (both, where they agree; a vote that is neither is left out).
struct SideDecision {
  double after_s;
  bool side, opening;
};

/// A member's informative decisions at one wall, by the side supposed.
struct WallDecisions {
  std::vector<SideDecision> as_left, as_right;  ///< each by time
};

struct SideHabit {
  Estimate habit;          ///< wall_side_habit
  Estimate left_share;     ///< left_share
  Estimate search_mean_s;  ///< wall_search_mean_s
  Estimate flip;           ///< a decision not its regime's (under 0.5)
  double log_likelihood = 0;
  long members = 0, walls = 0, decisions = 0;  ///< (walls: member-walls with decisions)
};

/// Fits the habit to `members` (each member's walls). Throws
/// std::invalid_argument for fewer than 10 informative decisions.
SideHabit fit_side_habit(const std::vector<std::vector<WallDecisions>>& members);

}  // namespace crowddrone::server::fit
