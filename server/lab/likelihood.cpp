#include "server/lab/likelihood.hpp"

#include <algorithm>
#include <boost/math/tools/minima.hpp>
#include <cmath>
#include <numeric>

namespace crowddrone::server::fit {

namespace {

constexpr double z95 = 1.959964;

// The inverse of symmetric `a` (n x n, row-major) by Gauss-Jordan elimination;
// empty when a pivot is not positive (not positive definite).
std::vector<double> inverse(std::vector<double> a, std::size_t n) {
  std::vector<double> inv(n * n, 0.0);
  for (std::size_t k = 0; k < n; ++k) inv[k * n + k] = 1;
  for (std::size_t k = 0; k < n; ++k) {
    const double pivot = a[k * n + k];
    if (!(pivot > 0) || !std::isfinite(pivot)) return {};
    for (std::size_t c = 0; c < n; ++c) {
      a[k * n + c] /= pivot;
      inv[k * n + c] /= pivot;
    }
    for (std::size_t r = 0; r < n; ++r)
      if (r != k) {
        const double f = a[r * n + k];
        for (std::size_t c = 0; c < n; ++c) {
          a[r * n + c] -= f * a[k * n + c];
          inv[r * n + c] -= f * inv[k * n + c];
        }
      }
  }
  return inv;
}

// The observed information (n x n) at v.
std::vector<double> information(const Search& s, std::span<const double> v) {
  const std::size_t n = v.size();
  const double step = s.step;
  std::vector<double> g(n * n);
  std::vector<double> w(v.begin(), v.end());
  for (std::size_t a = 0; a < n; ++a)
    for (std::size_t b = a; b < n; ++b) {
      auto at = [&](double da, double db) {
        std::copy(v.begin(), v.end(), w.begin());
        w[a] += da;
        w[b] += db;
        return total(s, w);
      };
      g[a * n + b] = g[b * n + a] =
          -(at(step, step) - at(step, -step) - at(-step, step) + at(-step, -step)) /
          (4 * step * step);
    }
  return g;
}

}  // namespace

double total(const Search& s, std::span<const double> at) {
  std::vector<double> c(s.clusters, 0.0);
  s.log_likelihood(at, c);
  return std::accumulate(c.begin(), c.end(), 0.0);
}

double ascend(const Search& s, std::vector<double>& v, std::size_t fixed, int rounds) {
  double best = total(s, v);
  std::vector<double> w;
  for (int round = 0; round < rounds; ++round) {
    const double before = best;
    for (std::size_t k = 0; k < v.size(); ++k) {
      if (k == fixed) continue;
      auto along = [&](double x) {
        w = v;
        w[k] = x;
        return -total(s, w);
      };
      const auto [x, f] = boost::math::tools::brent_find_minima(along, s.lo[k], s.hi[k], s.bits);
      if (-f > best) {
        v[k] = x;
        best = -f;
      }
    }
    if (best - before < s.gain) break;
  }
  return best;
}

std::vector<double> information_diagonal(const Search& s, std::span<const double> v) {
  const std::size_t n = v.size();
  const std::vector<double> g = information(s, v);
  std::vector<double> d(n);
  for (std::size_t k = 0; k < n; ++k) d[k] = g[k * n + k];
  return d;
}

std::vector<double> variances(const Search& s, std::span<const double> v, bool sandwich) {
  const std::size_t n = v.size();
  const std::vector<double> g = information(s, v);
  // The parameters kept: all, less those the likelihood says nothing of,
  // the least informed left out first, until the rest's information is
  // positive definite.
  std::vector<std::size_t> kept(n);
  std::iota(kept.begin(), kept.end(), std::size_t{0});
  std::vector<double> h;
  while (!kept.empty()) {
    const std::size_t m = kept.size();
    std::vector<double> block(m * m);
    for (std::size_t a = 0; a < m; ++a)
      for (std::size_t b = 0; b < m; ++b) block[a * m + b] = g[kept[a] * n + kept[b]];
    h = inverse(std::move(block), m);
    if (!h.empty()) break;
    kept.erase(std::min_element(kept.begin(), kept.end(), [&](std::size_t a, std::size_t b) {
      return !(g[a * n + a] >= g[b * n + b]);  // (a NaN first)
    }));
  }
  std::vector<double> var(n, 0.0);
  const std::size_t m = kept.size();
  if (!sandwich) {
    for (std::size_t a = 0; a < m; ++a) var[kept[a]] = h[a * m + a];
    return var;
  }
  // Each cluster's score by central differences.
  const double step = s.step;
  std::vector<double> score(s.clusters * m), up(s.clusters), down(s.clusters);
  std::vector<double> w(v.begin(), v.end());
  for (std::size_t a = 0; a < m; ++a) {
    const std::size_t k = kept[a];
    w[k] = v[k] + step;
    s.log_likelihood(w, up);
    w[k] = v[k] - step;
    s.log_likelihood(w, down);
    w[k] = v[k];
    for (std::size_t c = 0; c < s.clusters; ++c) score[c * m + a] = (up[c] - down[c]) / (2 * step);
  }
  std::vector<double> meat(m * m, 0.0);
  for (std::size_t c = 0; c < s.clusters; ++c)
    for (std::size_t a = 0; a < m; ++a)
      for (std::size_t b = 0; b < m; ++b) meat[a * m + b] += score[c * m + a] * score[c * m + b];
  for (std::size_t k = 0; k < m; ++k) {  // (H^-1 M H^-1)_kk
    double sum = 0;
    for (std::size_t a = 0; a < m; ++a)
      for (std::size_t b = 0; b < m; ++b) sum += h[k * m + a] * meat[a * m + b] * h[b * m + k];
    var[kept[k]] = sum;
  }
  return var;
}

Estimate wald(const Search& s, std::span<const double> v, std::size_t k, double variance,
              const std::function<double(double)>& back) {
  const bool known = variance > 0 && std::isfinite(variance);
  const double half = known ? z95 * std::sqrt(variance) : std::numeric_limits<double>::max();
  return Estimate{back(v[k]), back(std::max(s.lo[k], v[k] - half)),
                  back(std::min(s.hi[k], v[k] + half))};
}

}  // namespace crowddrone::server::fit
