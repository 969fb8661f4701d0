// The calibration statistics (server/lab/fitting.*): hand-worked small cases,
// recovery of known parameters from seeded samples, model choice by AIC, the
// coverage of the intervals, the Kolmogorov-Smirnov check, the logistic
// regression with and without separation, Wilson's interval, and bad input.
// Samples are drawn by inverting Boost.Math CDFs at uniforms made from a
// seeded std::mt19937_64 (whose output the standard fixes), so every sample,
// and every assertion on it, is the same on every standard library.
#include <algorithm>
#include <boost/math/distributions/exponential.hpp>
#include <boost/math/distributions/gamma.hpp>
#include <boost/math/distributions/lognormal.hpp>
#include <catch2/catch.hpp>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numeric>
#include <random>
#include <vector>

#include "server/lab/fitting.hpp"

using namespace crowddrone::server::fit;
namespace bm = boost::math;

namespace {

/// A uniform in (0, 1) from the top 53 bits of one draw.
double uniform(std::mt19937_64& rng) { return (static_cast<double>(rng() >> 11) + 0.5) * 0x1p-53; }

/// n values of the law `d`, by inversion.
template <class Dist>
std::vector<double> draw(const Dist& d, std::size_t n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::vector<double> x(n);
  for (double& v : x) v = bm::quantile(d, uniform(rng));
  return x;
}

/// The estimate is within `rel` of the truth, and its interval holds the truth and itself.
void check_recovers(const Estimate& e, double truth, double rel) {
  INFO("estimate " << e.value << " [" << e.lo << ", " << e.hi << "], truth " << truth);
  CHECK(e.value == Approx(truth).epsilon(rel));
  CHECK(e.lo < truth);
  CHECK(truth < e.hi);
  CHECK(e.lo < e.value);
  CHECK(e.value < e.hi);
}

bool finite(const Estimate& e) {
  return std::isfinite(e.value) && std::isfinite(e.lo) && std::isfinite(e.hi);
}

/// Kolmogorov's limiting tail P(sqrt(n) D > lambda) = 2 sum (-1)^(k-1) exp(-2 k^2 lambda^2),
/// summed here independently of Boost.
double kolmogorov_tail(double lambda) {
  double s = 0;
  for (int k = 1; k <= 100; ++k) s += (k % 2 ? 2 : -2) * std::exp(-2.0 * k * k * lambda * lambda);
  return s;
}

/// The gamma log-likelihood in closed form, with std::lgamma (not Boost).
double gamma_log_likelihood(const std::vector<double>& x, double k, double theta) {
  double l = 0;
  for (double v : x) l += (k - 1) * std::log(v) - v / theta - k * std::log(theta) - std::lgamma(k);
  return l;
}

constexpr double kTolerance = 0.05;  // relative, for every recovered parameter

}  // namespace

TEST_CASE("exponential and lognormal fits of a three-value sample, by hand", "[fitting]") {
  const std::vector<double> x = {1, 2, 3};
  const DistributionFit e = fit(Law::exponential, x);
  CHECK(e.law == Law::exponential);
  CHECK(e.n == 3);
  CHECK(e.parameters == 1);
  CHECK(e.p1.value == Approx(2.0));
  // 2 n xbar / chi2 quantiles of 6 degrees of freedom: 12 / 14.4494 and 12 / 1.23734 (tables).
  CHECK(e.p1.lo == Approx(12 / 14.449375).epsilon(1e-6));
  CHECK(e.p1.hi == Approx(12 / 1.237344).epsilon(1e-6));
  CHECK(std::isnan(e.p2.value));
  CHECK(std::isnan(e.p2.lo));
  CHECK(std::isnan(e.p2.hi));
  CHECK(e.mean == Approx(2.0));
  CHECK(e.median == Approx(2 * std::log(2.0)));
  CHECK(e.log_likelihood == Approx(-3 * std::log(2.0) - 3));  // -n log(mean) - n
  CHECK(e.aic == Approx(2 - 2 * e.log_likelihood));
  // F(x) = 1 - exp(-x/2) at 1, 2, 3 is 0.3935, 0.6321, 0.7769: the largest gap is F(1) - 0.
  CHECK(e.ks_statistic == Approx(1 - std::exp(-0.5)));
  CHECK(e.ks_p == Approx(kolmogorov_tail(std::sqrt(3.0) * e.ks_statistic)).epsilon(1e-6));

  // log x = 0, 1, 2: mu = 1, sigma = sqrt(2/3) (MLE), s = 1 (n - 1).
  const std::vector<double> y = {1, std::exp(1.0), std::exp(2.0)};
  const DistributionFit l = fit(Law::lognormal, y);
  CHECK(l.law == Law::lognormal);
  CHECK(l.parameters == 2);
  CHECK(l.p1.value == Approx(1.0));
  CHECK(l.p1.lo == Approx(1 - 4.302653 / std::sqrt(3.0)).epsilon(1e-6));  // t(0.975, 2)
  CHECK(l.p1.hi == Approx(1 + 4.302653 / std::sqrt(3.0)).epsilon(1e-6));
  CHECK(l.p2.value == Approx(std::sqrt(2.0 / 3)));
  CHECK(l.p2.lo == Approx(std::sqrt(2 / 7.377759)).epsilon(1e-6));   // chi2(0.975, 2)
  CHECK(l.p2.hi == Approx(std::sqrt(2 / 0.0506356)).epsilon(1e-5));  // chi2(0.025, 2)
  CHECK(l.median == Approx(std::exp(1.0)));
  CHECK(l.mean == Approx(std::exp(1 + 1.0 / 3)));
  // -sum log x - n log sigma - n/2 log(2 pi) - n/2.
  CHECK(l.log_likelihood ==
        Approx(-3 - 3 * std::log(std::sqrt(2.0 / 3)) - 1.5 * std::log(2 * M_PI) - 1.5));
  CHECK(l.aic == Approx(4 - 2 * l.log_likelihood));
}

TEST_CASE("the gamma fit solves its likelihood equations and is a maximum", "[fitting]") {
  const std::vector<double> x = draw(bm::gamma_distribution<double>(2.0, 1.5), 300, 11);
  const DistributionFit g = fit(Law::gamma, x);
  const double k = g.p1.value, theta = g.p2.value;
  double mean = 0, mean_log = 0;
  for (double v : x) {
    mean += v / x.size();
    mean_log += std::log(v) / x.size();
  }
  // d lnL / d theta = 0: k theta = mean. d lnL / d k = 0: log k - digamma(k) = log mean -
  // mean log, with digamma by a central difference of std::lgamma.
  CHECK(k * theta == Approx(mean).epsilon(1e-12));
  CHECK(g.mean == Approx(mean).epsilon(1e-12));
  const double h = 1e-5;
  const double digamma = (std::lgamma(k + h) - std::lgamma(k - h)) / (2 * h);
  CHECK(std::log(k) - digamma == Approx(std::log(mean) - mean_log).epsilon(1e-7));
  // Boost's log density summed agrees with the closed form, and moving away lowers it.
  const double best = gamma_log_likelihood(x, k, theta);
  CHECK(g.log_likelihood == Approx(best).epsilon(1e-10));
  for (double dk : {-0.01, 0.01})
    for (double dt : {-0.01, 0.0, 0.01}) CHECK(gamma_log_likelihood(x, k + dk, theta + dt) < best);
  CHECK(g.median == Approx(bm::median(bm::gamma_distribution<double>(k, theta))));
  CHECK(g.median < g.mean);  // right-skewed
  CHECK(g.aic == Approx(4 - 2 * g.log_likelihood));
}

TEST_CASE("exponential fit recovers the mean (0.5 s and 3 s)", "[fitting]") {
  for (double mean : {0.5, 3.0}) {
    INFO("mean " << mean);
    const auto x = draw(bm::exponential_distribution<double>(1 / mean), 5000, 1);
    const DistributionFit f = fit(Law::exponential, x);
    check_recovers(f.p1, mean, kTolerance);
    CHECK(f.n == 5000);
    CHECK(f.median == Approx(f.p1.value * std::log(2.0)));
  }
}

TEST_CASE("gamma fit recovers shape and scale (k = 0.7 and 3)", "[fitting]") {
  struct Case {
    double k, theta;
  };
  for (Case c : {Case{0.7, 2.0}, Case{3.0, 0.5}}) {
    INFO("k " << c.k << ", theta " << c.theta);
    const auto x = draw(bm::gamma_distribution<double>(c.k, c.theta), 5000, 2);
    const DistributionFit f = fit(Law::gamma, x);
    check_recovers(f.p1, c.k, kTolerance);
    check_recovers(f.p2, c.theta, kTolerance);
    CHECK(f.mean == Approx(c.k * c.theta).epsilon(kTolerance));
  }
}

TEST_CASE("lognormal fit recovers mu and sigma (sigma = 0.4 and 1.2)", "[fitting]") {
  struct Case {
    double mu, sigma;
  };
  for (Case c : {Case{-0.36, 0.4}, Case{2.0, 1.2}}) {
    INFO("mu " << c.mu << ", sigma " << c.sigma);
    const auto x = draw(bm::lognormal_distribution<double>(c.mu, c.sigma), 5000, 3);
    const DistributionFit f = fit(Law::lognormal, x);
    check_recovers(f.p1, c.mu, kTolerance);
    check_recovers(f.p2, c.sigma, kTolerance);
    CHECK(f.median == Approx(std::exp(c.mu)).epsilon(kTolerance));
  }
}

TEST_CASE("fit_all ranks the generating law first by AIC", "[fitting]") {
  const auto check_order = [](const std::vector<DistributionFit>& fits, Law best) {
    REQUIRE(fits.size() == 3);
    CHECK(fits[0].law == best);
    CHECK(fits[0].aic <= fits[1].aic);
    CHECK(fits[1].aic <= fits[2].aic);
    CHECK(fits[0].law != fits[1].law);
    CHECK(fits[1].law != fits[2].law);
    CHECK(fits[0].law != fits[2].law);
  };
  SECTION("gamma k = 3: the lognormal is far behind") {
    const auto fits = fit_all(draw(bm::gamma_distribution<double>(3.0, 0.5), 5000, 4));
    check_order(fits, Law::gamma);
    CHECK(fits[2].aic - fits[0].aic > 100);
  }
  SECTION("lognormal sigma = 1") {
    const auto fits = fit_all(draw(bm::lognormal_distribution<double>(0.0, 1.0), 5000, 5));
    check_order(fits, Law::lognormal);
    CHECK(fits[1].aic - fits[0].aic > 100);
  }
  SECTION("exponential") {
    // The gamma nests the exponential (k = 1) and gains about chi2(1)/2 in ln L: AIC keeps the
    // exponential unless that gain exceeds 1, which happens for ~16% of samples; this seed's
    // sample is one of the other 84%. The lognormal differs clearly.
    const auto fits = fit_all(draw(bm::exponential_distribution<double>(1 / 0.87), 5000, 6));
    check_order(fits, Law::exponential);
    CHECK(fits[1].law == Law::gamma);
    CHECK(fits[2].aic - fits[0].aic > 100);
  }
}

TEST_CASE("the exponential mean's 95% interval covers the truth about 95% of the time",
          "[fitting]") {
  const double mean = 1.5;
  int covers = 0;
  for (std::uint64_t seed = 100; seed < 300; ++seed) {
    const DistributionFit f =
        fit(Law::exponential, draw(bm::exponential_distribution<double>(1 / mean), 200, seed));
    covers += f.p1.lo < mean && mean < f.p1.hi;
  }
  INFO(covers << " of 200 intervals cover the mean");
  CHECK(covers >= 180);  // 90%
  CHECK(covers <= 198);  // 99%
}

TEST_CASE("Kolmogorov-Smirnov: large p for the true law, tiny for a wrong one", "[fitting]") {
  const auto g = draw(bm::gamma_distribution<double>(5.0, 0.2), 2000, 7);
  const DistributionFit right = fit(Law::gamma, g);
  const DistributionFit wrong = fit(Law::exponential, g);
  INFO("gamma: D " << right.ks_statistic << " p " << right.ks_p << "; exponential: D "
                   << wrong.ks_statistic << " p " << wrong.ks_p);
  CHECK(right.ks_p > 0.01);
  CHECK(wrong.ks_p < 1e-6);
  CHECK(right.ks_statistic < 0.05);
  CHECK(wrong.ks_statistic > 0.15);
  // D is a largest gap between two CDFs: in [0, 1].
  CHECK(right.ks_statistic > 0);
  CHECK(wrong.ks_statistic <= 1);
  const DistributionFit l =
      fit(Law::lognormal, draw(bm::lognormal_distribution<double>(-0.36, 0.4), 2000, 8));
  CHECK(l.ks_p > 0.01);
}

TEST_CASE("logistic regression recovers the turn tolerance", "[fitting]") {
  // P(turn) = 1 / (1 + exp(-(slope (x - 0.4)))), slope 12 per rad, x uniform in [0, 0.8] rad.
  const double slope = 12, threshold = 0.4, intercept = -slope * threshold;
  std::mt19937_64 rng(9);
  std::vector<double> x(5000);
  std::vector<std::uint8_t> y(x.size());
  for (std::size_t i = 0; i < x.size(); ++i) {
    x[i] = 0.8 * uniform(rng);
    y[i] = uniform(rng) < 1 / (1 + std::exp(-(intercept + slope * x[i])));
  }
  const Logistic m = logistic(x, y);
  CHECK(m.converged);
  CHECK(m.iterations > 1);
  CHECK(m.iterations < 20);
  CHECK(m.n == 5000);
  check_recovers(m.intercept, intercept, kTolerance);
  check_recovers(m.slope, slope, kTolerance);
  check_recovers(m.threshold, threshold, kTolerance);
  CHECK(m.threshold.value == Approx(-m.intercept.value / m.slope.value));
  // The score equations hold at the estimate: sum (y - p) = 0 and sum (y - p) x = 0.
  double r0 = 0, r1 = 0, ones = 0;
  for (std::size_t i = 0; i < x.size(); ++i) {
    const double p = 1 / (1 + std::exp(-(m.intercept.value + m.slope.value * x[i])));
    r0 += y[i] - p;
    r1 += (y[i] - p) * x[i];
    ones += y[i];
  }
  CHECK(std::abs(r0) < 1e-8);
  CHECK(std::abs(r1) < 1e-8);
  // The Wald half-widths again, from the information X'WX built here in the units of x and
  // inverted by hand; the threshold's by the delta method, gradient (-1/b, a/b^2).
  double i00 = 0, i01 = 0, i11 = 0;
  for (double v : x) {
    const double p = 1 / (1 + std::exp(-(m.intercept.value + m.slope.value * v)));
    i00 += p * (1 - p);
    i01 += p * (1 - p) * v;
    i11 += p * (1 - p) * v * v;
  }
  const double det = i00 * i11 - i01 * i01;
  const double vaa = i11 / det, vab = -i01 / det, vbb = i00 / det;
  const double a = m.intercept.value, b = m.slope.value, ga = -1 / b, gb = a / (b * b);
  const double z = 1.959964;
  CHECK(m.intercept.hi - m.intercept.value == Approx(z * std::sqrt(vaa)).epsilon(1e-5));
  CHECK(m.slope.hi - m.slope.value == Approx(z * std::sqrt(vbb)).epsilon(1e-5));
  CHECK(m.threshold.hi - m.threshold.value ==
        Approx(z * std::sqrt(ga * ga * vaa + 2 * ga * gb * vab + gb * gb * vbb)).epsilon(1e-5));
  CHECK(m.slope.value - m.slope.lo == Approx(m.slope.hi - m.slope.value));
  const double ybar = ones / x.size();
  CHECK(m.null_log_likelihood ==
        Approx(ones * std::log(ybar) + (x.size() - ones) * std::log(1 - ybar)));
  CHECK(m.log_likelihood > m.null_log_likelihood);
  CHECK(m.mcfadden_r2 == Approx(1 - m.log_likelihood / m.null_log_likelihood));
  CHECK(m.mcfadden_r2 > 0.3);
  CHECK(m.mcfadden_r2 < 1);
}

TEST_CASE("logistic regression under separation stops with finite output", "[fitting]") {
  std::vector<double> x(20);
  std::iota(x.begin(), x.end(), 0.0);  // 0, 1, ..., 19
  const auto labels = [](const std::vector<double>& xs, auto one) {
    std::vector<std::uint8_t> y(xs.size());
    std::transform(xs.begin(), xs.end(), y.begin(), [&](double v) { return one(v) ? 1 : 0; });
    return y;
  };
  const auto check_stopped = [](const Logistic& m) {
    CHECK_FALSE(m.converged);
    CHECK(m.iterations >= 1);
    CHECK(m.iterations < 100);
    CHECK(finite(m.intercept));
    CHECK(finite(m.slope));
    CHECK(finite(m.threshold));
    CHECK(std::isfinite(m.log_likelihood));
    CHECK(std::isfinite(m.mcfadden_r2));
    CHECK(m.mcfadden_r2 <= 1);
  };
  SECTION("complete: y = 1 from x = 10 on, or below it") {
    const Logistic m = logistic(x, labels(x, [](double v) { return v >= 10; }));
    check_stopped(m);
    CHECK(m.slope.value > 1);
    // The data are symmetric about 9.5, and so is every Newton iterate from the start.
    CHECK(m.threshold.value == Approx(9.5).margin(1e-6));
    CHECK(m.log_likelihood > -1e-9);  // stopped close to its supremum, 0
    // Swapping the labels mirrors the iteration: the same stop, the coefficients negated.
    const Logistic r = logistic(x, labels(x, [](double v) { return v < 10; }));
    check_stopped(r);
    CHECK(r.iterations == m.iterations);
    CHECK(r.slope.value == Approx(-m.slope.value));
    CHECK(r.intercept.value == Approx(-m.intercept.value));
    CHECK(r.threshold.value == Approx(9.5).margin(1e-6));
  }
  SECTION("quasi-complete: both classes at x = 10, one on each side of it otherwise") {
    std::vector<double> xq = x;
    xq.push_back(10);
    std::vector<std::uint8_t> y = labels(x, [](double v) { return v >= 10; });
    y.push_back(0);
    const Logistic m = logistic(xq, y);
    check_stopped(m);
    CHECK(m.slope.value > 1);
    CHECK(m.threshold.value == Approx(10).margin(0.01));
    // The supremum of ln L: the other 19 fitted exactly, P = 1/2 for the two at x = 10.
    CHECK(m.log_likelihood == Approx(-2 * std::log(2.0)).margin(1e-6));
  }
  SECTION("one overlap is enough for a maximum") {
    std::vector<std::uint8_t> y = labels(x, [](double v) { return v >= 10; });
    y[3] = 1;  // a 1 among the 0s
    const Logistic m = logistic(x, y);
    CHECK(m.converged);
    CHECK(m.iterations < 100);
    CHECK(finite(m.slope));
    CHECK(m.slope.value > 0);
  }
}

TEST_CASE("logistic regression refuses bad input", "[fitting]") {
  const std::vector<double> x = {0, 1, 2, 3, 4, 5, 6, 7, 8, 9};
  const std::vector<std::uint8_t> y = {0, 0, 1, 0, 1, 0, 1, 1, 0, 1};
  CHECK_NOTHROW(logistic(x, y));
  const std::vector<std::uint8_t> short_y(y.begin(), y.end() - 1);
  CHECK_THROWS_AS(logistic(x, short_y), std::invalid_argument);
  CHECK_THROWS_WITH(logistic(x, short_y), Catch::Contains("10 x values but 9 y values"));
  const std::vector<double> x9(x.begin(), x.end() - 1);
  CHECK_THROWS_WITH(logistic(x9, short_y), Catch::Contains("at least 10 observations, got 9"));
  auto y2 = y;
  y2[4] = 2;
  CHECK_THROWS_AS(logistic(x, y2), std::invalid_argument);
  CHECK_THROWS_WITH(logistic(x, y2), Catch::Contains("y must be 0 or 1; y 4 is 2"));
  for (double bad :
       {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity()}) {
    auto xb = x;
    xb[7] = bad;
    CHECK_THROWS_AS(logistic(xb, y), std::invalid_argument);
    CHECK_THROWS_WITH(logistic(xb, y), Catch::Contains("x must be finite; x 7"));
  }
  const std::vector<std::uint8_t> zeros(10, 0), ones(10, 1);
  CHECK_THROWS_WITH(logistic(x, zeros), Catch::Contains("all y are equal"));
  CHECK_THROWS_WITH(logistic(x, ones), Catch::Contains("all y are equal"));
  const std::vector<double> flat(10, 0.3);
  CHECK_THROWS_WITH(logistic(flat, y), Catch::Contains("all x are equal"));
}

TEST_CASE("proportion: Wilson's interval against hand-computed values", "[fitting]") {
  // z = 1.959964, z^2 = 3.841459, n = 10: centre (p + 0.192073) / 1.384146, half-width
  // 1.416009 sqrt(p (1 - p) / 10 + 0.009604).
  //   0/10: centre 0.138766, half 0.138766 -> [0, 0.277533] (= z^2 / (n + z^2))
  //   5/10: centre 0.5, half 0.263407 -> [0.236593, 0.763407]
  //  10/10: [0.722467, 1]
  const Estimate none = proportion(0, 10);
  CHECK(none.value == 0);
  CHECK(none.lo == Approx(0).margin(1e-12));
  CHECK(none.hi == Approx(0.277533).epsilon(1e-5));
  const Estimate half = proportion(5, 10);
  CHECK(half.value == 0.5);
  CHECK(half.lo == Approx(0.236593).epsilon(1e-5));
  CHECK(half.hi == Approx(0.763407).epsilon(1e-5));
  const Estimate all = proportion(10, 10);
  CHECK(all.value == 1);
  CHECK(all.lo == Approx(0.722467).epsilon(1e-5));
  CHECK(all.hi == Approx(1).margin(1e-12));
  CHECK(all.hi <= 1);
  CHECK(none.lo >= 0);
}

TEST_CASE("proportion refuses bad input", "[fitting]") {
  CHECK_THROWS_AS(proportion(0, 0), std::invalid_argument);
  CHECK_THROWS_WITH(proportion(0, 0), Catch::Contains("trials must be positive, got 0"));
  CHECK_THROWS_WITH(proportion(1, -3), Catch::Contains("trials must be positive, got -3"));
  CHECK_THROWS_AS(proportion(-1, 10), std::invalid_argument);
  CHECK_THROWS_WITH(proportion(-1, 10), Catch::Contains("successes must be in [0, 10], got -1"));
  CHECK_THROWS_WITH(proportion(11, 10), Catch::Contains("successes must be in [0, 10], got 11"));
}

TEST_CASE("the fits refuse bad samples", "[fitting]") {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  for (Law law : {Law::exponential, Law::gamma, Law::lognormal}) {
    INFO(to_string(law));
    CHECK_NOTHROW(fit(law, std::vector<double>{1, 2, 4}));
    CHECK_THROWS_AS(fit(law, std::vector<double>{1, 2}), std::invalid_argument);
    CHECK_THROWS_WITH(fit(law, std::vector<double>{1, 2}), Catch::Contains("at least 3 values"));
    CHECK_THROWS_WITH(fit(law, std::vector<double>{}), Catch::Contains("at least 3 values, got 0"));
    for (double bad : {0.0, -1.0, nan, inf}) {
      CHECK_THROWS_AS(fit(law, std::vector<double>{1, 2, bad, 4}), std::invalid_argument);
      CHECK_THROWS_WITH(fit(law, std::vector<double>{1, 2, bad, 4}),
                        Catch::Contains("positive and finite; value 2"));
    }
  }
  CHECK_THROWS_WITH(fit_all(std::vector<double>{1, 2}), Catch::Contains("at least 3 values"));
  CHECK_THROWS_WITH(fit_all(std::vector<double>{1, -2, 3}), Catch::Contains("positive and finite"));
  // No spread: the exponential still fits, the two-parameter laws cannot.
  const std::vector<double> same = {2, 2, 2, 2};
  CHECK(fit(Law::exponential, same).p1.value == Approx(2.0));
  CHECK_THROWS_WITH(fit(Law::gamma, same),
                    Catch::Contains("gamma needs values that are not all (nearly) equal"));
  CHECK_THROWS_WITH(fit(Law::lognormal, same), Catch::Contains("lognormal needs values"));
  // fit_all keeps the law that can be fitted.
  const auto only = fit_all(same);
  REQUIRE(only.size() == 1);
  CHECK(only.front().law == Law::exponential);
  // Nearly no spread (1e-7 relative): a gamma shape near 1e14 would be numerical noise.
  const std::vector<double> close = {1, 1 + 1e-7, 1 + 2e-7};
  CHECK(fit(Law::lognormal, close).p2.value > 0);
  CHECK_THROWS_WITH(fit(Law::gamma, close), Catch::Contains("exceeds 1e8"));
  CHECK_THROWS_WITH(fit(static_cast<Law>(7), std::vector<double>{1, 2, 3}),
                    Catch::Contains("unknown law 7"));
}

TEST_CASE("law names", "[fitting]") {
  CHECK(to_string(Law::exponential) == "exponential");
  CHECK(to_string(Law::gamma) == "gamma");
  CHECK(to_string(Law::lognormal) == "lognormal");
  CHECK_THROWS_WITH(to_string(static_cast<Law>(-1)), Catch::Contains("unknown law -1"));
}
