#include "server/lab/judgement.hpp"

#include <algorithm>
#include <array>
#include <boost/math/distributions/normal.hpp>
#include <cmath>
#include <functional>
#include <numbers>
#include <numeric>
#include <stdexcept>
#include <string>

#include "server/lab/likelihood.hpp"

namespace crowddrone::server::fit {

namespace {

constexpr std::size_t nodes = 16;       // quantiles of the reaction's law
constexpr double max_reaction_s = 5.0;  // as the model's (sim/bots.cpp)

double sigmoid(double v) { return 1 / (1 + std::exp(-v)); }

// The standard normal's quantiles at (k + 1/2) / nodes, scaled to a variance
// of 1 (the midpoints alone have 0.92: the fitted sigma would lean high).
std::array<double, nodes> reaction_quantiles() {
  std::array<double, nodes> z{};
  const boost::math::normal normal;
  double variance = 0;
  for (std::size_t k = 0; k < nodes; ++k) {
    z[k] = boost::math::quantile(normal, (static_cast<double>(k) + 0.5) / nodes);
    variance += z[k] * z[k] / nodes;
  }
  for (double& x : z) x /= std::sqrt(variance);
  return z;
}

// The standard normal CDF, by linear interpolation in a table over
// [-8, 8] (to about 1e-5: the likelihood's sum is over thousands of these).
class NormalCdf {
 public:
  NormalCdf() {
    for (std::size_t i = 0; i < table_.size(); ++i)
      table_[i] = 0.5 * std::erfc(-(lo + static_cast<double>(i) / per_unit) / std::numbers::sqrt2);
  }
  double operator()(double x) const {
    const double at = (x - lo) * per_unit;
    if (!(at > 0)) return 0;
    if (at >= static_cast<double>(table_.size() - 1)) return 1;
    const auto i = static_cast<std::size_t>(at);
    const double f = at - static_cast<double>(i);
    return table_[i] + f * (table_[i + 1] - table_[i]);
  }

 private:
  static constexpr double lo = -8, per_unit = 128;
  std::array<double, 16 * 128 + 1> table_{};
};

bool holds(std::optional<agg::Action> last, double e) {
  return (last == agg::Action::left && e > 0) || (last == agg::Action::right && e < 0);
}

// The parameters, on their open scales.
enum Parameter : std::size_t {
  log_median,
  log_sigma,
  log_tolerance,
  log_tolerance_sd,
  log_ratio,
  log_ratio_sd,
  logit_m
};

}  // namespace

Judgement fit_judgement(std::span<const JudgedVote> votes, std::size_t members,
                        double start_reaction_s, double start_tolerance_rad) {
  Judgement out;
  out.votes = static_cast<long>(votes.size());
  for (const JudgedVote& v : votes) {
    if (v.index >= v.times.size() || v.times.size() != v.actions.size() || v.seen.empty())
      throw std::invalid_argument("fit_judgement: a vote's index is out of its member's votes");
    if (!(v.dt_s > 0) || !std::isfinite(v.dt_s) || !std::isfinite(v.t_s()))
      throw std::invalid_argument("fit_judgement: a vote's time or sample spacing is not finite");
    if (v.index > 0 && (v.actions[v.index - 1] == agg::Action::left ||
                        v.actions[v.index - 1] == agg::Action::right))
      ++out.held;
  }
  if (out.votes < 100 || out.held < 20)
    throw std::invalid_argument("fit_judgement: " + std::to_string(out.votes) + " votes, " +
                                std::to_string(out.held) +
                                " after a turn vote (at least 100 and 20 needed)");
  std::vector<std::vector<std::size_t>> by_member(members);
  for (std::size_t i = 0; i < votes.size(); ++i) {
    if (votes[i].member >= members)
      throw std::invalid_argument("fit_judgement: a vote's member is out of range");
    by_member[votes[i].member].push_back(i);
  }
  for (const auto& own : by_member) out.members += own.empty() ? 0 : 1;
  if (!(start_reaction_s > 0) || !std::isfinite(start_reaction_s) || !(start_tolerance_rad > 0) ||
      !std::isfinite(start_tolerance_rad))
    throw std::invalid_argument("fit_judgement: the start is not a positive number");
  const std::array<double, nodes> z = reaction_quantiles();
  const NormalCdf cdf;

  // What each vote saw at each quantile of the reaction, kept while the
  // reaction's law is unchanged (most of the search moves the other
  // parameters): the log of the error's size, whether the member held a turn
  // to its side, and which way the vote went against it: +1 forward (its
  // probability the threshold's CDF above the error), -1 a turn toward the
  // error (the rest), 0 neither (a random action only).
  struct Look {
    double log_size;
    bool held;
    signed char sign;
  };
  std::vector<Look> seen(votes.size() * nodes);
  double cached_median = -1, cached_sigma = -1;
  auto look = [&](double median, double sigma) {
    if (median == cached_median && sigma == cached_sigma) return;
    cached_median = median;
    cached_sigma = sigma;
    for (std::size_t k = 0; k < nodes; ++k) {
      const double r = std::min(max_reaction_s, median * std::exp(sigma * z[k]));
      for (std::size_t i = 0; i < votes.size(); ++i) {
        const JudgedVote& v = votes[i];
        // (between samples, linearly, so that the likelihood moves smoothly
        // with the reaction; not across the wrap of the angle at the back)
        const double at = std::clamp((v.t_s() - r - v.view_delay_s) / v.dt_s, 0.0,
                                     static_cast<double>(v.seen.size() - 1));
        const auto j = static_cast<std::size_t>(at);
        const double a = v.seen[j], b = v.seen[std::min(j + 1, v.seen.size() - 1)],
                     f = at - static_cast<double>(j);
        const double e = std::abs(a - b) < std::numbers::pi ? a + f * (b - a) : (f < 0.5 ? a : b);
        // The last vote pressed before the look.
        std::size_t before = v.index;
        while (before > 0 && v.times[before - 1] >= v.t_s() - r) --before;
        const std::optional<agg::Action> last =
            before > 0 ? std::optional<agg::Action>(v.actions[before - 1]) : std::nullopt;
        const agg::Action toward = e > 0 ? agg::Action::left : agg::Action::right;
        seen[i * nodes + k] = {std::log(std::abs(e)), holds(last, e),
                               static_cast<signed char>(v.vote() == agg::Action::forward ? 1
                                                        : v.vote() == toward             ? -1
                                                                                         : 0)};
      }
    }
  };
  // ln L of member `member`'s votes at p.
  auto member_log_likelihood = [&](std::span<const double> p, std::size_t member) {
    const double log_free = p[log_tolerance], free_sd = std::exp(p[log_tolerance_sd]),
                 log_held = log_free + p[log_ratio],
                 held_sd = std::hypot(free_sd, std::exp(p[log_ratio_sd])), m = sigmoid(p[logit_m]);
    const double free_scale = 1 / free_sd, held_scale = 1 / held_sd;
    double sum = 0;
    for (std::size_t i : by_member[member]) {
      double p_judged = 0;
      for (std::size_t k = 0; k < nodes; ++k) {
        const Look& l = seen[i * nodes + k];
        // P(forward): the threshold is above |e|; P(turn) = 1 - P(forward).
        if (l.sign != 0)
          p_judged += cdf(l.sign * ((l.held ? log_held : log_free) - l.log_size) *
                          (l.held ? held_scale : free_scale));
      }
      sum += std::log(m / 4 + (1 - m) * p_judged / nodes);
    }
    return sum;
  };

  Search search;
  search.clusters = members;
  search.bits = 20;
  search.gain = 1e-3;  // (of a log-likelihood in the thousands)
  search.step = 0.02;  // (what was seen is sampled every 10 ms: 2% of a reaction or more)
  search.log_likelihood = [&](std::span<const double> p, std::span<double> per_member) {
    look(std::exp(p[log_median]), std::exp(p[log_sigma]));
    for (std::size_t mi = 0; mi < members; ++mi) per_member[mi] = member_log_likelihood(p, mi);
  };
  search.lo = {std::log(0.05),
               std::log(0.02),
               std::log(0.02),
               std::log(0.03),
               std::log(0.05),
               std::log(0.01),
               -9};
  search.hi = {std::log(max_reaction_s),
               std::log(2.0),
               std::log(3.0),
               std::log(2.0),
               std::log(2.0),
               std::log(2.0),
               3};
  std::vector<double> v{std::log(std::clamp(start_reaction_s, 0.1, 4.0)),
                        std::log(0.3),
                        std::log(std::clamp(start_tolerance_rad, 0.05, 2.0)),
                        std::log(0.3),
                        0.0,
                        std::log(0.1),
                        std::log(0.05 / 0.95)};
  out.log_likelihood = ascend(search, v);

  const std::vector<double> var = variances(search, v, true);
  auto estimate = [&](std::size_t k, const std::function<double(double)>& back) {
    return wald(search, v, k, var[k], back);
  };
  auto exp = [](double x) { return std::exp(x); };
  out.reaction_median_s = estimate(log_median, exp);
  out.reaction_sigma = estimate(log_sigma, exp);
  out.tolerance_rad = estimate(log_tolerance, exp);
  out.tolerance_spread = estimate(log_tolerance_sd, exp);
  out.release_ratio = estimate(log_ratio, exp);
  out.release_spread = estimate(log_ratio_sd, exp);
  out.mistake_rate = estimate(logit_m, sigmoid);

  return out;
}

}  // namespace crowddrone::server::fit
