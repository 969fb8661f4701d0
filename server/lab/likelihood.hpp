// Maximum likelihood over a few parameters, for the fits whose likelihood
// has no closed-form maximum (habits.hpp, judgement.hpp). The parameters
// are searched on open scales (logit, log) within bounds: coordinate ascent,
// each coordinate by Brent's method (Boost.Math), until a round gains
// little; intervals are Wald intervals on those scales, from the observed
// information (central differences, inverted by Gauss-Jordan elimination)
// or, for a likelihood that treats related observations as independent (a
// composite likelihood), from the sandwich H^-1 (sum_c g_c g_c^T) H^-1 over
// clusters c of related observations (g_c: a cluster's score).
#pragma once

#include <cstddef>
#include <functional>
#include <limits>
#include <span>
#include <vector>

#include "server/lab/fitting.hpp"

namespace crowddrone::server::fit {

/// The log-likelihood at a point, each cluster's contribution in its place of
/// `clusters` (sized by the caller; a likelihood with no clusters has one).
using Contributions = std::function<void(std::span<const double> at, std::span<double> clusters)>;

struct Search {
  Contributions log_likelihood;
  std::size_t clusters = 1;
  std::vector<double> lo, hi;  ///< bounds on each parameter's open scale
  int bits = 40;               ///< Brent's precision on each coordinate
  double gain = 1e-9;          ///< the ascent stops when a round gains less
  /// The central differences' step: larger for a likelihood that is smooth
  /// only at a coarser scale than its terms (one sampled in time, say).
  double step = 1e-3;
};

constexpr std::size_t no_coordinate = std::numeric_limits<std::size_t>::max();

/// The sum of the clusters' contributions at `at`.
double total(const Search& s, std::span<const double> at);

/// Coordinate ascent from `v` (moved to the maximum found), every coordinate
/// but `fixed`, for at most `rounds` rounds; returns ln L there.
double ascend(const Search& s, std::vector<double>& v, std::size_t fixed = no_coordinate,
              int rounds = 200);

/// The variance of each parameter's estimate at the maximum `v`, on its open
/// scale: the inverse observed information's diagonal, or with `sandwich`
/// the sandwich's. A parameter the likelihood says nothing of (the
/// information not positive definite with it: flat, or curving up) has 0,
/// and is left out of the others' (the least informed first).
std::vector<double> variances(const Search& s, std::span<const double> v, bool sandwich = false);

/// The observed information's diagonal at `v` (-d2 ln L / dv_k^2).
std::vector<double> information_diagonal(const Search& s, std::span<const double> v);

/// The 95% Wald interval of parameter k, within its bounds and mapped back
/// by `back`; the whole range where `variance` is not finite and positive.
Estimate wald(const Search& s, std::span<const double> v, std::size_t k, double variance,
              const std::function<double(double)>& back);

}  // namespace crowddrone::server::fit
