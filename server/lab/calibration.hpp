// `crowddrone calibrate`: the human crowd model (sim/crowd_model.hpp) fitted
// to recorded crowds. From each member's votes in the runs given:
//  - the gaps between votes: those up to `pause_threshold_s` are gaps within
//    a spell of voting (no departure between them), the rest pauses. The
//    shortest gap is the law's shift (interval_min_s); the gaps less the
//    shift are fitted by the exponential, gamma and lognormal laws, the best
//    by AIC kept. Pauses: an exponential has no memory, so each pause's
//    excess over the threshold is an exponential draw with the pause's own
//    mean. Spells: from the share of time spent voting (votes times the mean
//    gap over the time from a member's first to last vote).
//  - departures (member_left): the shortest absence after one, less one mean
//    gap, bounds leave_after_s; late joiners: members whose first vote comes
//    after the threshold, joined at U(0, max).
//  - what the members saw: each run replayed through its own aggregator,
//    the heading error to the pursuit target every 10 ms. A first reading:
//    the lag at which that error best explains the turn votes (the profile
//    likelihood of a logistic regression over lags) and the regression's
//    threshold (P(turn) = 1/2). From there the judgement's likelihood
//    (judgement.hpp) of the votes with no wall ahead gives the reaction
//    (median and log-sd), the tolerance and its spread, the mistake rate
//    and the hold of a turn (ratio and spread). With too few votes for it,
//    the first reading stands: the lag, the threshold, the mistake rate
//    from turns well within the tolerance (random actions, half of them
//    turns) and the spread of members' own thresholds.
//  - going around walls: the wall-side habit's likelihood (habits.hpp) of
//    the decisions after walls appeared, judged with the fitted values.
//  - the first turn vote after a wall appears is recorded beside them.
//  - spreads across members of the gaps: the variance of members' own log
//    means less their sampling variance.
// Parameters a log cannot tell keep the defaults and are listed as such.
#pragma once

#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "server/lab/fitting.hpp"
#include "server/lab/habits.hpp"
#include "server/lab/judgement.hpp"
#include "server/store/log_reader.hpp"
#include "sim/crowd_model.hpp"
#include "sim/scenario.hpp"

namespace crowddrone::server {

struct CalibrationRun {
  StoredRun run;
  const sim::Scenario* scenario;
};

struct CalibrateOptions {
  double pause_threshold_s = 4.0;  ///< a longer gap between two votes is a pause
};

/// One fitted parameter with its 95% interval, sample size and method.
struct FittedParameter {
  std::string name;
  double value = 0, lo = 0, hi = 0;
  long n = 0;
  std::string method;
};

struct Calibration {
  sim::HumanModel model;  ///< the defaults, with every fitted value in place
  std::vector<FittedParameter> fitted;
  std::vector<std::string> not_fitted;              ///< "NAME: why"
  std::vector<fit::DistributionFit> interval_laws;  ///< best first (AIC)
  std::optional<fit::Estimate> lag_s;      ///< the first reading's reaction (profile likelihood)
  std::optional<fit::Logistic> tolerance;  ///< the first reading's regression
  std::optional<fit::SideHabit> side_habit;
  std::optional<fit::Judgement> judgement;
  std::vector<double> wall_latency_s;  ///< first turn vote after each wall, per member voting then
  int runs = 0, members = 0;
  long votes = 0;
};

/// Fits the model to `runs`. Throws std::invalid_argument when they hold too
/// few votes to fit anything (fewer than 3 gaps within spells).
Calibration calibrate(const std::vector<CalibrationRun>& runs,
                      const CalibrateOptions& options = {});

/// The model file: to_json(model), each fitted parameter's source replaced
/// by "fitted: <what>" with its interval and n, plus "calibration" (the laws'
/// AIC table, the logistic fit, the runs) for the record.
nlohmann::json to_json(const Calibration& c, const std::string& what);

/// The fit as text: one line per parameter with its interval, the laws by
/// AIC with their Kolmogorov-Smirnov p, the logistic's McFadden R2.
std::string describe(const Calibration& c);

}  // namespace crowddrone::server
