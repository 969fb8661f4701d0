// The shared maximiser (server/lab/likelihood.hpp) on a likelihood whose
// answer is known: a normal sample's mean and log-sd, beside a parameter the
// likelihood does not depend on. The maximum is the sample's mean and its
// MLE sd; the variances are the Fisher information's (sigma^2 / n for the
// mean, 1 / 2n for log sigma), the sandwich's its formula over the clusters'
// scores; and the flat parameter has none, without taking the others' away.
#include <catch2/catch.hpp>
#include <cmath>
#include <numeric>
#include <random>

#include "server/lab/likelihood.hpp"

using namespace crowddrone::server::fit;

TEST_CASE("the maximiser finds a normal sample's mean and sd, and their variances", "[fit]") {
  std::mt19937_64 rng(9);
  std::normal_distribution<> draw(1.5, 2.0);
  constexpr std::size_t n = 400, clusters = 40;
  std::vector<double> x(n);
  for (double& xi : x) xi = draw(rng);
  const double mean = std::accumulate(x.begin(), x.end(), 0.0) / n;
  double ss = 0;
  for (double xi : x) ss += (xi - mean) * (xi - mean);
  const double sd = std::sqrt(ss / n);

  Search search;  // (mean, log sd, a parameter nothing depends on)
  search.clusters = clusters;
  search.lo = {-10, -3, -1};
  search.hi = {10, 3, 1};
  search.log_likelihood = [&](std::span<const double> v, std::span<double> per_cluster) {
    std::fill(per_cluster.begin(), per_cluster.end(), 0.0);
    for (std::size_t i = 0; i < n; ++i) {
      const double z = (x[i] - v[0]) / std::exp(v[1]);
      per_cluster[i % clusters] += -0.5 * z * z - v[1];
    }
  };
  std::vector<double> v{0, 0, 0.3};
  const double best = ascend(search, v);
  CHECK(v[0] == Approx(mean).margin(1e-4));
  CHECK(std::exp(v[1]) == Approx(sd).epsilon(1e-4));
  CHECK(best == Approx(total(search, v)));

  const std::vector<double> var = variances(search, v);
  REQUIRE(var.size() == 3);
  CHECK(var[0] == Approx(sd * sd / n).epsilon(0.01));
  CHECK(var[1] == Approx(1.0 / (2 * n)).epsilon(0.01));
  CHECK(var[2] == 0);  // flat: no variance, and the others' stand
  // The sandwich, against its formula: the clusters' scores
  // sum (x - mean) / sd^2 and sum (z^2 - 1) over the information's n / sd^2 and 2n.
  std::vector<double> g_mean(clusters, 0.0), g_log_sd(clusters, 0.0);
  for (std::size_t i = 0; i < n; ++i) {
    const double z = (x[i] - mean) / sd;
    g_mean[i % clusters] += z / sd;
    g_log_sd[i % clusters] += z * z - 1;
  }
  double meat_mean = 0, meat_log_sd = 0;
  for (std::size_t c = 0; c < clusters; ++c) {
    meat_mean += g_mean[c] * g_mean[c];
    meat_log_sd += g_log_sd[c] * g_log_sd[c];
  }
  const double information_mean = n / (sd * sd), information_log_sd = 2.0 * n;
  const std::vector<double> robust = variances(search, v, true);
  CHECK(robust[0] == Approx(meat_mean / (information_mean * information_mean)).epsilon(0.01));
  CHECK(robust[1] == Approx(meat_log_sd / (information_log_sd * information_log_sd)).epsilon(0.02));
  CHECK(robust[2] == 0);

  // Intervals: the mean's from its variance; the flat one's the whole range.
  const Estimate m = wald(search, v, 0, var[0], [](double y) { return y; });
  CHECK(m.lo == Approx(mean - 1.959964 * sd / std::sqrt(double(n))).epsilon(0.01));
  CHECK(m.hi == Approx(mean + 1.959964 * sd / std::sqrt(double(n))).epsilon(0.01));
  const Estimate flat = wald(search, v, 2, var[2], [](double y) { return y; });
  CHECK(flat.lo == -1);
  CHECK(flat.hi == 1);
}
