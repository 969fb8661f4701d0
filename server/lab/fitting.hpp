// The statistics `crowddrone calibrate` fits to the logs:
// maximum-likelihood fits of positive durations (vote intervals, reaction
// delays, pause lengths) to the exponential, gamma and lognormal laws with
// 95% confidence intervals, AIC and a Kolmogorov-Smirnov check; a logistic
// regression of a yes/no outcome on one variable (the turn tolerance); and a
// proportion with its Wilson interval. The workload is a few samples of a few
// thousand values per calibration, so the fits favour clarity over speed.
// Pure functions, no I/O, no global state; the distributions come from
// Boost.Math (header-only). Bad input throws std::invalid_argument.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "sim/crowd_model.hpp"

namespace crowddrone::server::fit {

/// A law for positive durations: the crowd model's own (one enum for both).
using Law = sim::IntervalLaw;
using sim::to_string;  // "exponential", "gamma" or "lognormal"

/// A point estimate with its 95% confidence interval [lo, hi].
struct Estimate {
  double value;
  double lo;
  double hi;
};

/// A law fitted by maximum likelihood to a sample of positive values.
struct DistributionFit {
  Law law;
  /// exponential: the mean (same unit as x); gamma: the shape k (no unit);
  /// lognormal: mu, the mean of log x.
  Estimate p1;
  /// exponential: unused (all NaN); gamma: the scale theta (unit of x);
  /// lognormal: sigma, the standard deviation of log x (MLE, divides by n).
  Estimate p2;
  double mean;            ///< the fitted law's mean (unit of x)
  double median;          ///< the fitted law's median (unit of x)
  double log_likelihood;  ///< ln L at the estimates, sum of the log densities
  int parameters;         ///< free parameters: 1 (exponential) or 2
  double aic;             ///< Akaike's criterion, 2 parameters - 2 ln L; lower is better
  double ks_statistic;    ///< Kolmogorov-Smirnov D = sup |F_n - F| against the fitted CDF
  /// P(D' >= D) from Boost.Math's (asymptotic) Kolmogorov-Smirnov distribution with n.
  /// The parameters were fitted to the same sample, so this p is conservative (too large).
  double ks_p;
  int n;  ///< sample size
};

/// Fits `law` to `x` by maximum likelihood.
/// Throws std::invalid_argument for fewer than 3 values, a value <= 0 or not finite, an
/// unknown law, and (gamma, lognormal) a sample whose values are all equal (no spread to
/// fit a second parameter to); the gamma also for a shape above 1e8 (values equal to about
/// 1e-4 relative).
DistributionFit fit(Law law, std::span<const double> x);

/// The three laws fitted to `x`, sorted by AIC, best first; a law that cannot be fitted
/// (gamma and lognormal on values all equal, say) is left out. Throws for bad input as
/// fit() does, and when no law can be fitted.
std::vector<DistributionFit> fit_all(std::span<const double> x);

/// A logistic regression P(y = 1 | x) = 1 / (1 + exp(-(intercept + slope x))), by maximum
/// likelihood (Newton-Raphson), with Wald 95% intervals from the inverse Hessian.
struct Logistic {
  Estimate intercept;
  Estimate slope;  ///< per unit of x
  /// The x where P = 0.5, -intercept / slope, CI by the delta method (not finite if the
  /// fitted slope is exactly 0).
  Estimate threshold;
  double log_likelihood;
  double null_log_likelihood;  ///< ln L of the intercept-only model
  double mcfadden_r2;          ///< 1 - ln L / ln L0, in [0, 1]
  int n;                       ///< observations
  int iterations;              ///< Newton steps taken (at most 100)
  /// False when the steps did not settle within 100 iterations, or when the data are
  /// separated (one class entirely on one side of some x): then no maximum exists, the
  /// iteration stops once ln L improves by less than 1e-12, and the estimates, finite,
  /// are only where it stopped (a steep slope with very wide intervals).
  bool converged;
};

/// Fits the logistic regression of `y` (each 0 or 1) on `x`.
/// Throws std::invalid_argument when the sizes differ, for fewer than 10 observations,
/// a y other than 0 or 1, an x not finite, all y equal, or all x equal.
Logistic logistic(std::span<const double> x, std::span<const std::uint8_t> y);

/// The share successes / trials with its 95% Wilson score interval (inside [0, 1]).
/// Throws std::invalid_argument for trials <= 0 or successes outside [0, trials].
Estimate proportion(long successes, long trials);

}  // namespace crowddrone::server::fit
