#include "aggregators/borda.hpp"

namespace crowddrone::agg {

Decision borda_winner(const std::array<double, action_count>& tallies) {
  const double f = tallies[index(Action::forward)];
  const double b = tallies[index(Action::backward)];
  const double l = tallies[index(Action::left)];
  const double r = tallies[index(Action::right)];
  const double none = 2.0 * (f + b + l + r);  // every ranking gives no-motion 2 (Eq. 8)
  // Eq. 9: linear candidates (forward, none, backward); angular (left, none, right).
  const int linear = borda_component(3 * f + b + l + r, none, f + 3 * b + l + r);
  const int angular = borda_component(3 * l + r + f + b, none, l + 3 * r + f + b);
  return {linear, angular};  // Eq. 10, one election per component
}

void RealTimeBorda::advance(double t_s, DecisionSink&) {
  t_s_ = t_s;
  if (weighted_) {
    boundaries_.advance(t_s, [&](double T_s) {
      window_.expire(T_s);
      window_.recalculate_weights(params_.alpha);  // Eq. 6, as Real-Time Majority
    });
  }
  window_.expire(t_s);
}

void RealTimeBorda::vote(double t_s, MemberId member, Action action, DecisionSink& out) {
  advance(t_s, out);
  window_.add(t_s, member, action);
  if (weighted_) {
    out.decide(t_s, borda_winner(window_.weighted()));
  } else {
    const auto& c = window_.counts();  // integers: exact sums
    out.decide(t_s, borda_winner({static_cast<double>(c[0]), static_cast<double>(c[1]),
                                  static_cast<double>(c[2]), static_cast<double>(c[3])}));
  }
}

void RealTimeBorda::leave(double t_s, MemberId member, DecisionSink& out) {
  advance(t_s, out);
  window_.leave(member);
}

Snapshot RealTimeBorda::snapshot() const { return snapshot_of(name(), t_s_, window_); }

}  // namespace crowddrone::agg
