#include "aggregators/kemeny.hpp"

#include <limits>

namespace crowddrone::agg {

namespace {

// The original code's rank tables, candidates in order (first, none, third).
using Ranking = std::array<double, 3>;
constexpr std::array<Ranking, 3> rankings = {{
    {0, 0.9, 2},  // voted for the first candidate
    {2, 0.9, 0},  // voted for the third candidate
    {2, 1.9, 2},  // voted on the other component
}};

// The six strict rankings in lexicographic order, as position numbers.
using Permutation = std::array<int, 3>;
constexpr std::array<Permutation, 6> permutations = {
    {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}}};

constexpr int sign(double v) { return (v > 0) - (v < 0); }

constexpr int kendall_tau(const Permutation& p, const Ranking& r) {
  int tau = 0;
  for (int i = 0; i < 3; ++i)
    for (int j = i + 1; j < 3; ++j)
      if (sign(p[i] - p[j]) * sign(r[i] - r[j]) < 0) ++tau;
  return tau;
}

constexpr int top_of(const Permutation& p) { return p[0] == 0 ? 0 : (p[1] == 0 ? 1 : 2); }

// distance[p][k]: Kendall tau between permutation p and ranking kind k.
constexpr auto distance = [] {
  std::array<std::array<int, 3>, 6> d{};
  for (std::size_t p = 0; p < permutations.size(); ++p)
    for (std::size_t k = 0; k < rankings.size(); ++k)
      d[p][k] = kendall_tau(permutations[p], rankings[k]);
  return d;
}();

}  // namespace

int kemeny_component(int first, int third, int other) {
  const std::array<int, 3> members = {first, third, other};
  if (first + third + other == 0) return 0;
  long best_total = std::numeric_limits<long>::max();
  int best_worst = std::numeric_limits<int>::max();
  double best_cost = std::numeric_limits<double>::infinity();
  int best_top = 1;
  for (std::size_t p = 0; p < permutations.size(); ++p) {
    long total = 0;
    int worst = 0;
    double cost = 0;
    const int top = top_of(permutations[p]);
    for (std::size_t k = 0; k < rankings.size(); ++k) {
      if (members[k] == 0) continue;
      total += static_cast<long>(members[k]) * distance[p][k];
      worst = std::max(worst, distance[p][k]);
      cost = std::max(cost, rankings[k][top]);
    }
    // Strictly better only, so that a full tie keeps the lexicographically first.
    if (total < best_total || (total == best_total && worst < best_worst) ||
        (total == best_total && worst == best_worst && cost < best_cost)) {
      best_total = total;
      best_worst = worst;
      best_cost = cost;
      best_top = top;
    }
  }
  return best_top == 0 ? 1 : (best_top == 2 ? -1 : 0);
}

Decision kemeny_winner(const std::array<int, action_count>& counts) {
  const int f = counts[index(Action::forward)];
  const int b = counts[index(Action::backward)];
  const int l = counts[index(Action::left)];
  const int r = counts[index(Action::right)];
  return {kemeny_component(f, b, l + r), kemeny_component(l, r, f + b)};
}

void RealTimeKemeny::advance(double t_s, DecisionSink&) {
  t_s_ = t_s;
  window_.expire(t_s);
}

void RealTimeKemeny::vote(double t_s, MemberId member, Action action, DecisionSink& out) {
  advance(t_s, out);
  window_.add(t_s, member, action);
  out.decide(t_s, kemeny_winner(window_.counts()));
}

void RealTimeKemeny::leave(double t_s, MemberId member, DecisionSink& out) {
  advance(t_s, out);
  window_.leave(member);
}

Snapshot RealTimeKemeny::snapshot() const { return snapshot_of(name(), t_s_, window_); }

}  // namespace crowddrone::agg
