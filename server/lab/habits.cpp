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
// Below this logit (h under 0.005) the fit finds no habit; below the
// second (h under 0.1), h's interval is its profile likelihood's.
constexpr double no_habit_logit = -5.3;
constexpr double small_habit_logit = -2.2;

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

SideHabit fit_side_habit(const std::vector<std::vector<WallDecisions>>& members) {
  SideHabit out;
  for (const auto& m : members) {
    bool any = false;
    for (const WallDecisions& w : m) {
      // (the same decisions, supposing either side)
      const long n = static_cast<long>(std::max(w.as_left.size(), w.as_right.size()));
      out.decisions += n;
      out.walls += n > 0 ? 1 : 0;
      any = any || n > 0;
    }
    out.members += any ? 1 : 0;
  }
  if (out.decisions < 10)
    throw std::invalid_argument("fit_side_habit: " + std::to_string(out.decisions) +
                                " informative decisions after walls (at least 10 needed)");

  // The log-likelihood at (logit h, logit l, log mu, logit 2 flip).
  constexpr std::size_t dims = 4;
  using Point = std::array<double, dims>;
  auto log_likelihood = [&](const Point& v) {
    const double h = sigmoid(v[0]), l = sigmoid(v[1]), mu = std::exp(v[2]),
                 flip = sigmoid(v[3]) / 2;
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
  const Point lo{-logit_bound, -logit_bound, log_mu_lo, -logit_bound},
      hi{logit_bound, logit_bound, log_mu_hi, logit_bound};
  // Coordinate ascent from `v`, each coordinate but `fixed` by Brent's
  // method (Boost.Math), until a round gains less than 1e-9; ln L at the end.
  auto maximise = [&](Point& v, std::size_t fixed) {
    double best = log_likelihood(v);
    for (int round = 0; round < 200; ++round) {
      const double before = best;
      for (std::size_t k = 0; k < dims; ++k) {
        if (k == fixed) continue;
        auto along = [&](double x) {
          Point w = v;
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
    return best;
  };
  // From h = 1/2, l = 1/2, mu = 3 s, flip = 0.05.
  Point v{0, 0, std::log(3.0), std::log(0.1 / 0.9)};
  const double best = maximise(v, dims);
  out.log_likelihood = best;

  // The observed information by central differences, and its inverse by
  // Gauss-Jordan elimination (it is symmetric positive definite at a
  // maximum inside the bounds; a pivot that is not positive says the
  // information is missing).
  constexpr double step = 1e-3;
  std::array<std::array<double, 2 * dims>, dims> g{};
  for (std::size_t a = 0; a < dims; ++a) {
    for (std::size_t b = a; b < dims; ++b) {
      auto at = [&](double da, double db) {
        Point w = v;
        w[a] += da;
        w[b] += db;
        return log_likelihood(w);
      };
      g[a][b] = g[b][a] = -(at(step, step) - at(step, -step) - at(-step, step) + at(-step, -step)) /
                          (4 * step * step);
    }
    g[a][dims + a] = 1;
  }
  const double flip_information = g[3][3];
  bool definite = true;
  for (std::size_t k = 0; k < dims && definite; ++k) {
    const double pivot = g[k][k];
    definite = pivot > 0 && std::isfinite(pivot);
    if (!definite) break;
    for (double& x : g[k]) x /= pivot;
    for (std::size_t r = 0; r < dims; ++r)
      if (r != k) {
        const double f = g[r][k];
        for (std::size_t c = 0; c < 2 * dims; ++c) g[r][c] -= f * g[k][c];
      }
  }
  // An interval on the open scale, mapped back; the whole range where the
  // information says nothing (a flat or curved-up likelihood).
  auto estimate = [&](std::size_t k, auto back) {
    const double variance = definite ? g[k][dims + k] : 0;
    const bool known = variance > 0 && std::isfinite(variance);
    const double half = known ? z95 * std::sqrt(variance) : std::numeric_limits<double>::max();
    return Estimate{back(v[k]), back(std::max(lo[k], v[k] - half)),
                    back(std::min(hi[k], v[k] + half))};
  };
  out.habit = estimate(0, sigmoid);
  out.left_share = estimate(1, sigmoid);
  out.search_mean_s = estimate(2, [](double x) { return std::exp(x); });
  out.flip = estimate(3, [](double x) { return sigmoid(x) / 2; });
  if (v[0] < small_habit_logit) {
    // A small habit: near h = 0 the side and the search hardly change ln L,
    // so h's Wald interval is not to be trusted; its bounds are where its
    // profile likelihood (the others maximised) falls 1.92 below the best,
    // found by bisection on the logit scale.
    auto profile = [&](double logit_h) {
      Point w = v;
      w[0] = logit_h;
      return maximise(w, 0);
    };
    auto crossing = [&](double inside, double outside) {
      if (profile(outside) >= best - 1.92) return outside;
      for (int i = 0; i < 14; ++i) {  // to 0.0015 on the logit scale
        const double mid = (inside + outside) / 2;
        (profile(mid) >= best - 1.92 ? inside : outside) = mid;
      }
      return outside;
    };
    out.habit.hi = sigmoid(crossing(v[0], hi[0]));
    out.habit.lo = sigmoid(crossing(v[0], lo[0]));
  }
  if (v[0] < no_habit_logit) {
    // No habit: the side and the search are not known; flip's interval from
    // its own curvature.
    out.habit.value = 0;
    out.habit.lo = 0;
    out.left_share = {v[1], 0, 1};
    out.search_mean_s = {std::exp(v[2]), std::exp(lo[2]), std::exp(hi[2])};
    if (flip_information > 0) {
      const double half = z95 / std::sqrt(flip_information);
      out.flip = {sigmoid(v[3]) / 2, sigmoid(std::max(lo[3], v[3] - half)) / 2,
                  sigmoid(std::min(hi[3], v[3] + half)) / 2};
    }
  }
  return out;
}

}  // namespace crowddrone::server::fit
