// The statistics of the evaluation report: means with 95% confidence
// intervals (Student's t), and Welch's two-sample t-test with its p-value,
// as the paper's comparisons use; and the Mann-Whitney rank test, for a
// metric some runs leave undefined (censored: ranked behind every value).
// Pure functions; no I/O. The t and normal distributions come from
// Boost.Math (header-only).
#pragma once

#include <span>
#include <utility>

namespace crowddrone::server::stats {

struct Summary {
  int n = 0;
  double mean = 0;
  double sd = 0;         ///< sample standard deviation (n - 1)
  double ci95_half = 0;  ///< half-width of the 95% confidence interval of the mean
};

Summary summarize(std::span<const double> x);

struct Welch {
  double t = 0;
  double df = 0;
  double p = 1;  ///< two-sided
};

/// Welch's t-test of mean(a) = mean(b). Needs at least two values on each side;
/// with no variance at all, p is 1 for equal means and 0 otherwise.
Welch welch(std::span<const double> a, std::span<const double> b);

struct MannWhitney {
  double u = 0;  ///< U of a: pairs (x in a, y in b) with x > y, ties counting half
  double z = 0;  ///< the normal approximation's, with the tie and continuity corrections
  double p = 1;  ///< two-sided
  double mean_rank_a = 0, mean_rank_b = 0;  ///< in the pooled ranking (1 = smallest)
};

/// The Mann-Whitney U test of "a and b come from one distribution". Values
/// may be +infinity (a run whose metric is censored above every value: they
/// tie with each other); NaN is not allowed. Needs at least one value on each
/// side; with every value tied, p is 1.
MannWhitney mann_whitney(std::span<const double> a, std::span<const double> b);

/// The 95% interval of a normal population's sd from a sample's sd `sd` of n
/// values (n >= 2): sd sqrt((n - 1) / chi2(0.975 or 0.025, n - 1)).
std::pair<double, double> sd_ci95(double sd, std::size_t n);

// Student's t distribution with `df` degrees of freedom, from Boost.Math.
// Outside the domain (df <= 0 or NaN, q outside (0, 1)) Boost's default
// policy throws (std::domain_error, std::overflow_error).

/// P(T <= t).
double t_cdf(double t, double df);
/// P(T > t), computed as the complement so that tiny tails keep their precision.
double t_tail(double t, double df);
/// The q-quantile of Student's t (0 < q < 1).
double t_quantile(double q, double df);

}  // namespace crowddrone::server::stats
