#include "server/lab/statistics.hpp"

#include <boost/math/distributions/students_t.hpp>
#include <cmath>
#include <limits>

namespace crowddrone::server::stats {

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

}  // namespace crowddrone::server::stats
