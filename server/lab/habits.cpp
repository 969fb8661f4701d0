#include "server/lab/habits.hpp"

#include <cmath>
#include <functional>
#include <limits>
#include <span>
#include <stdexcept>

#include "server/lab/likelihood.hpp"

namespace crowddrone::server::fit {

namespace {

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

  // The log-likelihood at (logit h, logit l, log mu, logit 2 flip), each
  // member's in its place.
  Search search;
  search.clusters = members.size();
  search.log_likelihood = [&](std::span<const double> v, std::span<double> per_member) {
    const double h = sigmoid(v[0]), l = sigmoid(v[1]), mu = std::exp(v[2]),
                 flip = sigmoid(v[3]) / 2;
    for (std::size_t i = 0; i < members.size(); ++i) {
      double left = 1, right = 1;
      for (const WallDecisions& w : members[i]) {
        left *= wall_probability(w.as_left, h, mu, flip);
        right *= wall_probability(w.as_right, h, mu, flip);
      }
      per_member[i] =
          std::log(std::max(l * left + (1 - l) * right, std::numeric_limits<double>::min()));
    }
  };
  search.lo = {-logit_bound, -logit_bound, log_mu_lo, -logit_bound};
  search.hi = {logit_bound, logit_bound, log_mu_hi, logit_bound};
  // From h = 1/2, l = 1/2, mu = 3 s, flip = 0.05.
  std::vector<double> v{0, 0, std::log(3.0), std::log(0.1 / 0.9)};
  const double best = ascend(search, v);
  out.log_likelihood = best;

  const std::vector<double> var = variances(search, v);
  auto estimate = [&](std::size_t k, const std::function<double(double)>& back) {
    return wald(search, v, k, var[k], back);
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
      std::vector<double> w = v;
      w[0] = logit_h;
      return ascend(search, w, 0);
    };
    auto crossing = [&](double inside, double outside) {
      if (profile(outside) >= best - 1.92) return outside;
      for (int i = 0; i < 14; ++i) {  // to 0.0015 on the logit scale
        const double mid = (inside + outside) / 2;
        (profile(mid) >= best - 1.92 ? inside : outside) = mid;
      }
      return outside;
    };
    out.habit.hi = sigmoid(crossing(v[0], search.hi[0]));
    out.habit.lo = sigmoid(crossing(v[0], search.lo[0]));
  }
  if (v[0] < no_habit_logit) {
    // No habit: the side and the search are not known; flip's interval from
    // its own curvature.
    out.habit.value = 0;
    out.habit.lo = 0;
    out.left_share = {sigmoid(v[1]), 0, 1};
    out.search_mean_s = {std::exp(v[2]), std::exp(search.lo[2]), std::exp(search.hi[2])};
    const double flip_information = information_diagonal(search, v)[3];
    if (flip_information > 0)
      out.flip = wald(search, v, 3, 1 / flip_information, [](double x) { return sigmoid(x) / 2; });
  }
  return out;
}

}  // namespace crowddrone::server::fit
