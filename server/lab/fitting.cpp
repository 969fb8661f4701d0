#include "server/lab/fitting.hpp"
#include "server/lab/statistics.hpp"

#include <algorithm>
#include <array>
#include <boost/math/distributions/chi_squared.hpp>
#include <boost/math/distributions/exponential.hpp>
#include <boost/math/distributions/gamma.hpp>
#include <boost/math/distributions/kolmogorov_smirnov.hpp>
#include <boost/math/distributions/lognormal.hpp>
#include <boost/math/distributions/normal.hpp>
#include <boost/math/distributions/students_t.hpp>
#include <boost/math/special_functions/digamma.hpp>
#include <boost/math/special_functions/trigamma.hpp>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace crowddrone::server::fit {

namespace bm = boost::math;

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

/// z such that P(|Z| < z) = 0.95 (1.959964...).
double z95() { return bm::quantile(bm::normal_distribution<double>(), 0.975); }

double chi2_quantile(double df, double q) {
  return bm::quantile(bm::chi_squared_distribution<double>(df), q);
}

void check_sample(std::span<const double> x) {
  if (x.size() < 3)
    throw std::invalid_argument("fit: needs at least 3 values, got " + std::to_string(x.size()));
  for (std::size_t i = 0; i < x.size(); ++i)
    if (!std::isfinite(x[i]) || x[i] <= 0)
      throw std::invalid_argument("fit: every value must be positive and finite; value " +
                                  std::to_string(i) + " is " + std::to_string(x[i]));
}

double mean_of(std::span<const double> x) {
  double sum = 0;
  for (double v : x) sum += v;
  return sum / static_cast<double>(x.size());
}

double mean_log_of(std::span<const double> x) {
  double sum = 0;
  for (double v : x) sum += std::log(v);
  return sum / static_cast<double>(x.size());
}

/// Fills the fields every law shares from the fitted Boost.Math distribution `d`.
template <class Dist>
void finish(DistributionFit& f, const Dist& d, std::span<const double> x) {
  f.n = static_cast<int>(x.size());
  f.mean = bm::mean(d);
  f.median = bm::median(d);
  f.log_likelihood = 0;
  for (double v : x) f.log_likelihood += bm::logpdf(d, v);
  f.aic = 2.0 * f.parameters - 2.0 * f.log_likelihood;

  std::vector<double> sorted(x.begin(), x.end());
  std::sort(sorted.begin(), sorted.end());
  const double n = static_cast<double>(sorted.size());
  double dmax = 0;
  for (std::size_t i = 0; i < sorted.size(); ++i) {
    const double F = bm::cdf(d, sorted[i]);
    dmax = std::max({dmax, static_cast<double>(i + 1) / n - F, F - static_cast<double>(i) / n});
  }
  f.ks_statistic = dmax;
  // The parameters come from this very sample, so the fitted CDF is closer to it than the
  // true one would be: the p-value is conservative (a Lilliefors-type correction would lower
  // it). Boost's distribution is the asymptotic one in n, fine for the sizes used here.
  f.ks_p = bm::cdf(bm::complement(bm::kolmogorov_smirnov_distribution<double>(n), dmax));
}

DistributionFit fit_exponential(std::span<const double> x) {
  const double n = static_cast<double>(x.size());
  const double m = mean_of(x);
  DistributionFit f{};
  f.law = Law::exponential;
  // 2 n mean(x) / mean ~ chi2(2n): exact interval.
  f.p1 = {m, 2 * n * m / chi2_quantile(2 * n, 0.975), 2 * n * m / chi2_quantile(2 * n, 0.025)};
  f.p2 = {kNaN, kNaN, kNaN};
  f.parameters = 1;
  finish(f, bm::exponential_distribution<double>(1 / m), x);
  return f;
}

DistributionFit fit_lognormal(std::span<const double> x) {
  const double n = static_cast<double>(x.size());
  const double mu = mean_log_of(x);
  double ss = 0;
  for (double v : x) ss += (std::log(v) - mu) * (std::log(v) - mu);
  if (!(ss > 0)) throw std::invalid_argument("fit: lognormal needs values that are not all equal");
  const double sigma = std::sqrt(ss / n);  // MLE
  const double s = std::sqrt(ss / (n - 1));
  const double half =
      bm::quantile(bm::students_t_distribution<double>(n - 1), 0.975) * s / std::sqrt(n);
  DistributionFit f{};
  f.law = Law::lognormal;
  f.p1 = {mu, mu - half, mu + half};
  // (n - 1) s^2 / sigma^2 ~ chi2(n - 1).
  const auto [sigma_lo, sigma_hi] = stats::sd_ci95(s, x.size());
  f.p2 = {sigma, sigma_lo, sigma_hi};
  f.parameters = 2;
  finish(f, bm::lognormal_distribution<double>(mu, sigma), x);
  return f;
}

DistributionFit fit_gamma(std::span<const double> x) {
  const double n = static_cast<double>(x.size());
  const double m = mean_of(x);
  // The likelihood equation of the shape: log k - digamma(k) = s, with s > 0 by Jensen's
  // inequality unless every value is the same.
  const double s = std::log(m) - mean_log_of(x);
  if (!(s > 0))
    throw std::invalid_argument("fit: gamma needs values that are not all (nearly) equal");
  // Minka (2002), "Estimating a Gamma distribution": within 1.5% of the root; Newton then
  // takes a few steps.
  double k = (3 - s + std::sqrt((s - 3) * (s - 3) + 24 * s)) / (12 * s);
  for (int i = 0; i < 100; ++i) {
    const double g = std::log(k) - bm::digamma(k) - s;
    const double dg = 1 / k - bm::trigamma(k);
    double next = k - g / dg;
    if (!(next > 0)) next = k / 2;  // log k - digamma(k) is convex: an overshoot lands left
    const bool done = std::abs(next - k) <= 1e-14 * k;
    k = next;
    if (done) break;
  }
  // A shape this large means values equal to about 1e-4 relative (CV = 1 / sqrt(k)); beyond
  // it 1 / (k trigamma(k) - 1) loses its digits, and near 1e11 Boost's CDF gives up.
  if (!(k <= 1e8))
    throw std::invalid_argument("fit: gamma needs values that are not all (nearly) equal, shape " +
                                std::to_string(k) + " exceeds 1e8");
  const double theta = m / k;
  // Observed information at the maximum: n [[trigamma(k), 1/theta], [1/theta, k/theta^2]].
  // Its inverse gives var(k) = k / (n D) and var(theta) = trigamma(k) theta^2 / (n D),
  // with D = k trigamma(k) - 1 (> 0 for every k).
  const double tg = bm::trigamma(k);
  const double D = k * tg - 1;
  const double se_k = std::sqrt(k / (n * D));
  const double se_theta = theta * std::sqrt(tg / (n * D));
  const double z = z95();
  // A Wald interval can reach below 0 for small samples; a shape or scale cannot.
  const double tiny = std::numeric_limits<double>::min();
  DistributionFit f{};
  f.law = Law::gamma;
  f.p1 = {k, std::max(k - z * se_k, tiny), k + z * se_k};
  f.p2 = {theta, std::max(theta - z * se_theta, tiny), theta + z * se_theta};
  f.parameters = 2;
  finish(f, bm::gamma_distribution<double>(k, theta), x);
  return f;
}

/// The logistic function 1 / (1 + exp(-eta)), and log of it, without overflow.
double sigmoid(double eta) {
  return eta >= 0 ? 1 / (1 + std::exp(-eta)) : std::exp(eta) / (1 + std::exp(eta));
}
double log_sigmoid(double eta) {
  return eta >= 0 ? -std::log1p(std::exp(-eta)) : eta - std::log1p(std::exp(eta));
}

/// ln L, its gradient and the information matrix X'WX of a logistic model at (a, b), on x
/// already standardised.
struct LogisticState {
  double log_likelihood = 0;
  std::array<double, 2> gradient{};
  double i00 = 0, i01 = 0, i11 = 0;
  double det() const { return i00 * i11 - i01 * i01; }
};

LogisticState evaluate(std::span<const double> z, std::span<const std::uint8_t> y, double a,
                       double b) {
  LogisticState s;
  for (std::size_t i = 0; i < z.size(); ++i) {
    const double eta = a + b * z[i];
    const double p = sigmoid(eta), q = sigmoid(-eta);  // q = 1 - p without cancellation
    s.log_likelihood += y[i] ? log_sigmoid(eta) : log_sigmoid(-eta);
    const double r = (y[i] ? 1.0 : 0.0) - p;
    s.gradient[0] += r;
    s.gradient[1] += r * z[i];
    const double w = p * q;
    s.i00 += w;
    s.i01 += w * z[i];
    s.i11 += w * z[i] * z[i];
  }
  return s;
}

bool usable(const LogisticState& s) {
  return std::isfinite(s.log_likelihood) && std::isfinite(s.det()) && s.det() > 0;
}

}  // namespace

DistributionFit fit(Law law, std::span<const double> x) {
  check_sample(x);
  switch (law) {
    case Law::exponential: return fit_exponential(x);
    case Law::gamma: return fit_gamma(x);
    case Law::lognormal: return fit_lognormal(x);
  }
  throw std::invalid_argument("fit: unknown law " + std::to_string(static_cast<int>(law)));
}

std::vector<DistributionFit> fit_all(std::span<const double> x) {
  check_sample(x);  // bad input throws as it does for every law
  std::vector<DistributionFit> fits;
  std::string why;
  for (Law law : {Law::exponential, Law::gamma, Law::lognormal}) {
    try {
      fits.push_back(fit(law, x));
    } catch (const std::invalid_argument& e) {  // this law cannot be fitted: the others can
      why = e.what();
    }
  }
  if (fits.empty()) throw std::invalid_argument(why);
  std::stable_sort(
      fits.begin(), fits.end(),
      [](const DistributionFit& l, const DistributionFit& r) { return l.aic < r.aic; });
  return fits;
}

Logistic logistic(std::span<const double> x, std::span<const std::uint8_t> y) {
  if (x.size() != y.size())
    throw std::invalid_argument("logistic: " + std::to_string(x.size()) + " x values but " +
                                std::to_string(y.size()) + " y values");
  if (x.size() < 10)
    throw std::invalid_argument("logistic: needs at least 10 observations, got " +
                                std::to_string(x.size()));
  const double n = static_cast<double>(x.size());
  double ones = 0, sum = 0;
  for (std::size_t i = 0; i < x.size(); ++i) {
    if (y[i] > 1)
      throw std::invalid_argument("logistic: y must be 0 or 1; y " + std::to_string(i) + " is " +
                                  std::to_string(y[i]));
    if (!std::isfinite(x[i]))
      throw std::invalid_argument("logistic: x must be finite; x " + std::to_string(i) + " is " +
                                  std::to_string(x[i]));
    ones += y[i];
    sum += x[i];
  }
  if (ones == 0 || ones == n)
    throw std::invalid_argument("logistic: all y are equal (" + std::to_string(y[0]) +
                                "), nothing to regress");

  // Newton's method is affine invariant, but the arithmetic is not: iterate on x
  // standardised to mean 0 and standard deviation 1, and map the result back.
  const double mx = sum / n;
  double ss = 0;
  for (double v : x) ss += (v - mx) * (v - mx);
  const double sx = std::sqrt(ss / n);
  const auto [lo, hi] = std::minmax_element(x.begin(), x.end());
  if (*lo == *hi || !(sx > 0))
    throw std::invalid_argument("logistic: all x are equal, no slope to fit");
  std::vector<double> z(x.size());
  for (std::size_t i = 0; i < x.size(); ++i) z[i] = (x[i] - mx) / sx;

  // Separation: one class entirely on one side of some x (ties at the boundary allowed).
  // Then ln L keeps rising towards its supremum as |slope| grows, and no maximum exists.
  const double inf = std::numeric_limits<double>::infinity();
  double max0 = -inf, min0 = inf, max1 = -inf, min1 = inf;
  for (std::size_t i = 0; i < x.size(); ++i) {
    if (y[i]) {
      max1 = std::max(max1, x[i]);
      min1 = std::min(min1, x[i]);
    } else {
      max0 = std::max(max0, x[i]);
      min0 = std::min(min0, x[i]);
    }
  }
  const bool separated = max0 <= min1 || max1 <= min0;

  const double ybar = ones / n;
  const double null_ll = ones * std::log(ybar) + (n - ones) * std::log1p(-ybar);

  // Start at the intercept-only maximum.
  double a = std::log(ybar / (1 - ybar)), b = 0;
  LogisticState s = evaluate(z, y, a, b);
  Logistic out{};
  out.converged = false;
  for (int it = 0; it < 100 && usable(s); ++it) {
    const double det = s.det();
    const double da = (s.i11 * s.gradient[0] - s.i01 * s.gradient[1]) / det;
    const double db = (s.i00 * s.gradient[1] - s.i01 * s.gradient[0]) / det;
    if (!std::isfinite(da) || !std::isfinite(db)) break;
    // Converged: the step is below 1e-10 relative to the (standardised) coefficients.
    const bool small =
        std::max(std::abs(da), std::abs(db)) <= 1e-10 * std::max({1.0, std::abs(a), std::abs(b)});
    // Halve the step while it lowers ln L (rarely needed from the intercept-only start).
    double t = 1;
    LogisticState next = evaluate(z, y, a + da, b + db);
    for (int h = 0; h < 30 && !small && usable(next) && next.log_likelihood < s.log_likelihood;
         ++h) {
      t /= 2;
      next = evaluate(z, y, a + t * da, b + t * db);
    }
    if (!usable(next)) break;  // keep the last finite point (the weights underflowed)
    if (!small && next.log_likelihood < s.log_likelihood) break;  // no progress possible
    const double gain = next.log_likelihood - s.log_likelihood;
    a += t * da;
    b += t * db;
    s = next;
    out.iterations = it + 1;
    if (small) {
      out.converged = !separated;
      break;
    }
    // Separated: ln L approaches its supremum geometrically; stop when it has (nearly) got
    // there, long before exp(-slope x) underflows, so everything stays finite.
    if (separated && gain < 1e-12) break;
  }

  // Wald intervals from the inverse of the information (= minus the Hessian) at the estimate.
  const double det = s.det();
  const double caa = s.i11 / det, cab = -s.i01 / det, cbb = s.i00 / det;
  const double zq = z95();
  const auto wald = [zq](double value, double var) {
    const double half = zq * std::sqrt(var);
    return Estimate{value, value - half, value + half};
  };
  // Back to the units of x: slope = b / sx, intercept = a - b mx / sx.
  const double r = mx / sx;
  out.slope = wald(b / sx, cbb / (sx * sx));
  out.intercept = wald(a - b * r, caa - 2 * r * cab + r * r * cbb);
  // Threshold: t = mx + sx (-a / b); delta method with gradient (-1/b, a/b^2) in (a, b).
  const double ga = -1 / b, gb = a / (b * b);
  out.threshold =
      wald(mx - sx * a / b, sx * sx * (ga * ga * caa + 2 * ga * gb * cab + gb * gb * cbb));
  out.log_likelihood = s.log_likelihood;
  out.null_log_likelihood = null_ll;
  out.mcfadden_r2 = 1 - s.log_likelihood / null_ll;
  out.n = static_cast<int>(x.size());
  return out;
}

Estimate proportion(long successes, long trials) {
  if (trials <= 0)
    throw std::invalid_argument("proportion: trials must be positive, got " +
                                std::to_string(trials));
  if (successes < 0 || successes > trials)
    throw std::invalid_argument("proportion: successes must be in [0, " + std::to_string(trials) +
                                "], got " + std::to_string(successes));
  const double n = static_cast<double>(trials);
  const double p = static_cast<double>(successes) / n;
  const double z = z95(), z2 = z * z;
  // Wilson (1927): centre (p + z^2/2n) / (1 + z^2/n), half-width
  // z / (1 + z^2/n) sqrt(p (1 - p) / n + z^2 / 4n^2).
  const double centre = (p + z2 / (2 * n)) / (1 + z2 / n);
  const double half = z / (1 + z2 / n) * std::sqrt(p * (1 - p) / n + z2 / (4 * n * n));
  return {p, std::max(0.0, centre - half), std::min(1.0, centre + half)};
}

}  // namespace crowddrone::server::fit
