#include "server/lab/statistics.hpp"

#include <algorithm>
#include <boost/math/distributions/chi_squared.hpp>
#include <boost/math/distributions/normal.hpp>
#include <boost/math/distributions/students_t.hpp>
#include <cmath>
#include <limits>
#include <utility>
#include <vector>

namespace crowddrone::server::stats {

std::pair<double, double> sd_ci95(double sd, std::size_t n) {
  const boost::math::chi_squared_distribution<double> chi2(static_cast<double>(n - 1));
  const double k = static_cast<double>(n - 1);
  return {sd * std::sqrt(k / boost::math::quantile(chi2, 0.975)),
          sd * std::sqrt(k / boost::math::quantile(chi2, 0.025))};
}

double t_cdf(double t, double df) {
  return boost::math::cdf(boost::math::students_t_distribution<double>(df), t);
}

double t_tail(double t, double df) {
  return boost::math::cdf(
      boost::math::complement(boost::math::students_t_distribution<double>(df), t));
}

double t_quantile(double q, double df) {
  return boost::math::quantile(boost::math::students_t_distribution<double>(df), q);
}

Summary summarize(std::span<const double> x) {
  Summary s;
  s.n = static_cast<int>(x.size());
  if (s.n == 0) return s;
  double sum = 0;
  for (double v : x) sum += v;
  s.mean = sum / s.n;
  if (s.n < 2) return s;
  double ss = 0;
  for (double v : x) ss += (v - s.mean) * (v - s.mean);
  s.sd = std::sqrt(ss / (s.n - 1));
  s.ci95_half = t_quantile(0.975, s.n - 1) * s.sd / std::sqrt(static_cast<double>(s.n));
  return s;
}

Welch welch(std::span<const double> a, std::span<const double> b) {
  const Summary x = summarize(a), y = summarize(b);
  Welch w;
  if (x.n < 2 || y.n < 2) return w;
  const double va = x.sd * x.sd / x.n, vb = y.sd * y.sd / y.n;
  if (va + vb == 0) {
    w.p = x.mean == y.mean ? 1.0 : 0.0;
    w.t = x.mean == y.mean ? 0.0 : std::numeric_limits<double>::infinity();
    return w;
  }
  w.t = (x.mean - y.mean) / std::sqrt(va + vb);
  w.df = (va + vb) * (va + vb) / (va * va / (x.n - 1) + vb * vb / (y.n - 1));
  w.p = 2 * t_tail(std::abs(w.t), w.df);
  return w;
}

MannWhitney mann_whitney(std::span<const double> a, std::span<const double> b) {
  MannWhitney r;
  const std::size_t na = a.size(), nb = b.size(), n = na + nb;
  if (na == 0 || nb == 0) return r;
  // Pooled ranks, ties averaged (+inf ties with +inf).
  std::vector<std::pair<double, bool>> all;  // value, from a
  all.reserve(n);
  for (double x : a) all.emplace_back(x, true);
  for (double y : b) all.emplace_back(y, false);
  std::sort(all.begin(), all.end(),
            [](const auto& l, const auto& rr) { return l.first < rr.first; });
  double rank_a = 0, ties = 0;
  for (std::size_t i = 0; i < n;) {
    std::size_t j = i;
    while (j < n && all[j].first == all[i].first) ++j;
    const double rank = (static_cast<double>(i + 1) + static_cast<double>(j)) / 2;
    const double t = static_cast<double>(j - i);
    ties += t * t * t - t;
    for (std::size_t k = i; k < j; ++k)
      if (all[k].second) rank_a += rank;
    i = j;
  }
  const double fa = static_cast<double>(na), fb = static_cast<double>(nb),
               fn = static_cast<double>(n);
  r.u = rank_a - fa * (fa + 1) / 2;
  r.mean_rank_a = rank_a / fa;
  r.mean_rank_b = (fn * (fn + 1) / 2 - rank_a) / fb;
  const double mean = fa * fb / 2;
  const double var = fa * fb / 12 * ((fn + 1) - ties / (fn * (fn - 1)));
  if (!(var > 0)) return r;
  const double d = r.u - mean;
  r.z = (d > 0 ? d - 0.5 : d < 0 ? d + 0.5 : 0) / std::sqrt(var);
  r.p = std::min(1.0, 2 * boost::math::cdf(boost::math::complement(
                              boost::math::normal_distribution<double>(), std::abs(r.z))));
  return r;
}

}  // namespace crowddrone::server::stats
