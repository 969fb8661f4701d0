// The report's statistics against textbook values and an independent integration.
#include <catch2/catch.hpp>
#include <cmath>
#include <limits>
#include <vector>

#include "server/lab/statistics.hpp"

using namespace crowddrone::server::stats;

namespace {
// P(|T| > t) by Simpson integration of Student's density: independent of the code under test.
double two_sided_by_integration(double t, double df) {
  auto pdf = [df](double x) {
    return std::exp(std::lgamma((df + 1) / 2) - std::lgamma(df / 2)) / std::sqrt(df * M_PI) *
           std::pow(1 + x * x / df, -(df + 1) / 2);
  };
  const int n = 200000;
  const double h = std::abs(t) / n;
  double s = pdf(0) + pdf(std::abs(t));
  for (int i = 1; i < n; ++i) s += (i % 2 ? 4 : 2) * pdf(i * h);
  return 1 - 2 * (s * h / 3);
}
}  // namespace

TEST_CASE("Student's t quantiles and tails match the tables", "[stats]") {
  CHECK(t_quantile(0.975, 1) == Approx(12.7062).epsilon(1e-5));
  CHECK(t_quantile(0.975, 9) == Approx(2.262157).epsilon(1e-6));
  CHECK(t_quantile(0.975, 10) == Approx(2.228139).epsilon(1e-6));
  CHECK(t_quantile(0.975, 30) == Approx(2.042272).epsilon(1e-6));
  CHECK(t_quantile(0.995, 20) == Approx(2.845340).epsilon(1e-6));
  CHECK(t_cdf(0, 7) == Approx(0.5));
  CHECK(2 * (1 - t_cdf(2.228139, 10)) == Approx(0.05).epsilon(1e-5));
  for (double df : {2.5, 5.882, 17.0})
    for (double t : {0.3, 1.0, 2.0, 4.0})
      CHECK(2 * (1 - t_cdf(t, df)) == Approx(two_sided_by_integration(t, df)).margin(1e-8));
  // Closed forms: df = 1 is Cauchy, P(T <= t) = 1/2 + atan(t)/pi; df = 2 has
  // P(T <= t) = 1/2 + t / (2 sqrt(2 + t^2)).
  for (double t : {-3.0, -0.5, 0.7, 2.0, 10.0}) {
    CHECK(t_cdf(t, 1) == Approx(0.5 + std::atan(t) / M_PI).margin(1e-12));
    CHECK(t_cdf(t, 2) == Approx(0.5 + t / (2 * std::sqrt(2 + t * t))).margin(1e-12));
    CHECK(t_tail(t, 2) == Approx(1 - t_cdf(t, 2)).margin(1e-12));
  }
  // The tail keeps its precision where 1 - cdf would round to 0.
  CHECK(t_tail(40, 30) > 0);
  CHECK(t_tail(40, 30) < 1e-25);
}

TEST_CASE("mean and 95% confidence interval", "[stats]") {
  const std::vector<double> x = {2, 4, 4, 4, 5, 5, 7, 9};
  const Summary s = summarize(x);
  CHECK(s.n == 8);
  CHECK(s.mean == Approx(5.0));
  CHECK(s.sd == Approx(2.138090).epsilon(1e-6));  // sqrt(32 / 7)
  CHECK(s.ci95_half == Approx(2.364624 * 2.138090 / std::sqrt(8.0)).epsilon(1e-5));
  CHECK(summarize(std::vector<double>{3.0}).ci95_half == 0);
}

TEST_CASE("Welch's t-test", "[stats]") {
  const std::vector<double> a = {1, 2, 3, 4, 5}, b = {2, 4, 6, 8, 10};
  const Welch w = welch(a, b);
  // se^2 = 2.5/5 + 10/5 = 2.5; t = -3 / sqrt(2.5); df = 6.25 / (0.25/4 + 4/4) = 5.882353.
  CHECK(w.t == Approx(-3 / std::sqrt(2.5)));
  CHECK(w.df == Approx(5.882353).epsilon(1e-6));
  CHECK(w.p == Approx(two_sided_by_integration(w.t, w.df)).margin(1e-8));
  CHECK(w.p > 0.1);
  CHECK(w.p < 0.12);
  // Clearly different groups: tiny p; identical ones: p = 1.
  const std::vector<double> lo = {1.0, 1.1, 0.9, 1.05, 0.95}, hi = {3.0, 3.1, 2.9, 3.05, 2.95};
  CHECK(welch(lo, hi).p < 1e-6);
  CHECK(welch(lo, lo).p == Approx(1.0));
  const std::vector<double> same = {2, 2, 2};
  CHECK(welch(same, same).p == 1.0);
}

TEST_CASE("the interval of a standard deviation, from the chi-squared law", "[stats]") {
  // sqrt(9 / chi2) with chi2(0.975, 9) = 19.0228 and chi2(0.025, 9) = 2.70039: 0.68784, 1.82561.
  const auto [lo, hi] = sd_ci95(1.0, 10);
  CHECK(lo == Approx(0.68784).margin(1e-5));
  CHECK(hi == Approx(1.82561).margin(1e-5));
  // With 2 df, chi2 quantile q is -2 ln(1 - q): 2 sqrt(2 / 7.3778), 2 sqrt(2 / 0.050636).
  const auto [lo3, hi3] = sd_ci95(2.0, 3);
  CHECK(lo3 == Approx(1.04132).margin(1e-4));
  CHECK(hi3 == Approx(12.5695).margin(1e-3));
}

TEST_CASE("the Mann-Whitney rank test, with ties and censored values", "[stats]") {
  // R: wilcox.test(1:3, 4:6, exact = FALSE, correct = TRUE) gives W = 0, p = 0.08086.
  const std::vector<double> a = {1, 2, 3}, b = {4, 5, 6};
  const MannWhitney u = mann_whitney(a, b);
  CHECK(u.u == 0);
  CHECK(u.p == Approx(0.08086).margin(5e-6));
  CHECK(u.mean_rank_a == Approx(2));
  CHECK(u.mean_rank_b == Approx(5));
  CHECK(mann_whitney(b, a).u == 9);
  CHECK(mann_whitney(b, a).p == Approx(u.p));
  // +infinity (a censored run) ranks last and ties with its like: ranks 1, 2, 3, then 5, 5,
  // 5; U = 8 - 6 = 2; var = 9/12 (7 - 24/30) = 4.65; z = (2 - 4.5 + 0.5) / sqrt(4.65).
  const double never = std::numeric_limits<double>::infinity();
  const std::vector<double> c = {1, 2, never}, d = {never, never, 3};
  const MannWhitney t = mann_whitney(c, d);
  CHECK(t.u == 2);
  CHECK(t.z == Approx(-2 / std::sqrt(4.65)));
  CHECK(t.p == Approx(std::erfc(2 / std::sqrt(4.65) / std::sqrt(2.0))));
  // All tied: no evidence; an empty side: no test.
  const std::vector<double> all = {never, never};
  CHECK(mann_whitney(all, all).p == 1.0);
  CHECK(mann_whitney(a, std::vector<double>{}).p == 1.0);
  // Two groups of ten apart: p well under the report's Bonferroni level (0.005).
  std::vector<double> lo, hi;
  for (int i = 0; i < 10; ++i) {
    lo.push_back(i);
    hi.push_back(100 + i);
  }
  CHECK(mann_whitney(lo, hi).p < 0.001);
}
