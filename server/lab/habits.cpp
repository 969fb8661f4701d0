#include "server/lab/habits.hpp"

#include <array>
#include <boost/math/tools/minima.hpp>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace crowddrone::server::fit {

namespace {

constexpr double z95 = 1.959964;
// The parameters are searched on open scales: logit h and logit l within
// +-12, log mu within the model's range of wall_search_mean_s.
constexpr double logit_bound = 12;
const double log_mu_lo = std::log(0.05), log_mu_hi = std::log(60.0);

double sigmoid(double v) { return 1 / (1 + std::exp(-v)); }

// P_w(s) for one wall's decisions supposing side s.
double wall_probability(const std::vector<SideDecision>& d, double h, double mu, double flip) {
  const std::size_t n = d.size();
  // gap[i]: the probability of decisions i..n-1 in the opening's regime.
  std::vector<double> gap(n + 1, 1.0);
  for (std::size_t i = n; i-- > 0;) gap[i] = gap[i + 1] * (d[i].opening ? 1 - flip : flip);
  double searched = 0, side = 1;  // side: decisions 0..j-1 in the side's regime
  double survive = 1;             // P(search > a_j), a_0 = 0
  for (std::size_t j = 0; j <= n; ++j) {
    const double next = j < n ? std::exp(-d[j].after_s / mu) : 0.0;
    searched += (survive - next) * side * gap[j];
    if (j < n) side *= d[j].side ? 1 - flip : flip;
    survive = next;
  }
  return (1 - h) * gap[0] + h * searched;
}

}  // namespace

SideHabit fit_side_habit(const std::vector<std::vector<WallDecisions>>& members, double flip) {
  if (!(flip >= 0 && flip < 0.5))
    throw std::invalid_argument("fit_side_habit: the flip probability must be in [0, 0.5)");
  SideHabit out;
  for (const auto& m : members) {
    bool any = false;
    for (const WallDecisions& w : m) {
      const long n = static_cast<long>(w.as_left.size() + w.as_right.size());
      out.decisions += n;
      out.walls += n > 0 ? 1 : 0;
      any = any || n > 0;
    }
    out.members += any ? 1 : 0;
  }
  if (out.decisions < 10)
    throw std::invalid_argument("fit_side_habit: " + std::to_string(out.decisions) +
                                " informative decisions after walls (at least 10 needed)");

  // The log-likelihood at (logit h, logit l, log mu).
  auto log_likelihood = [&](const std::array<double, 3>& v) {
    const double h = sigmoid(v[0]), l = sigmoid(v[1]), mu = std::exp(v[2]);
    double sum = 0;
    for (const auto& m : members) {
      double left = 1, right = 1;
      for (const WallDecisions& w : m) {
        left *= wall_probability(w.as_left, h, mu, flip);
        right *= wall_probability(w.as_right, h, mu, flip);
      }
      sum += std::log(std::max(l * left + (1 - l) * right, std::numeric_limits<double>::min()));
    }
    return sum;
  };
  const std::array<double, 3> lo{-logit_bound, -logit_bound, log_mu_lo},
      hi{logit_bound, logit_bound, log_mu_hi};
  // Coordinate ascent, each coordinate by Brent's method (Boost.Math), from
  // h = 1/2, l = 1/2, mu = 3 s, until a round gains less than 1e-9.
  std::array<double, 3> v{0, 0, std::log(3.0)};
  double best = log_likelihood(v);
  for (int round = 0; round < 200; ++round) {
    const double before = best;
    for (std::size_t k = 0; k < 3; ++k) {
      auto along = [&](double x) {
        std::array<double, 3> w = v;
        w[k] = x;
        return -log_likelihood(w);
      };
      const auto [x, f] = boost::math::tools::brent_find_minima(along, lo[k], hi[k], 40);
      if (-f > best) {
        v[k] = x;
        best = -f;
      }
    }
    if (best - before < 1e-9) break;
  }
  out.log_likelihood = best;

  // The observed information by central differences, and its inverse.
  constexpr double step = 1e-3;
  std::array<std::array<double, 3>, 3> info{};
  for (std::size_t a = 0; a < 3; ++a)
    for (std::size_t b = a; b < 3; ++b) {
      auto at = [&](double da, double db) {
        std::array<double, 3> w = v;
        w[a] += da;
        w[b] += db;
        return log_likelihood(w);
      };
      info[a][b] = info[b][a] =
          -(at(step, step) - at(step, -step) - at(-step, step) + at(-step, -step)) /
          (4 * step * step);
    }
  const auto& m = info;
  const double det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) -
                     m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0]) +
                     m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
  std::array<double, 3> variance{};
  variance[0] = (m[1][1] * m[2][2] - m[1][2] * m[2][1]) / det;
  variance[1] = (m[0][0] * m[2][2] - m[0][2] * m[2][0]) / det;
  variance[2] = (m[0][0] * m[1][1] - m[0][1] * m[1][0]) / det;
  // An interval on the open scale, mapped back; the whole range where the
  // information says nothing (a flat or curved-up likelihood).
  auto estimate = [&](std::size_t k, auto back) {
    const bool known = det > 0 && variance[k] > 0 && std::isfinite(variance[k]);
    const double half = known ? z95 * std::sqrt(variance[k]) : std::numeric_limits<double>::max();
    return Estimate{back(v[k]), back(std::max(lo[k], v[k] - half)),
                    back(std::min(hi[k], v[k] + half))};
  };
  out.habit = estimate(0, sigmoid);
  out.left_share = estimate(1, sigmoid);
  out.search_mean_s = estimate(2, [](double x) { return std::exp(x); });
  return out;
}

}  // namespace crowddrone::server::fit
