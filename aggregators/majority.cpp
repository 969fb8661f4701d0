#include "aggregators/majority.hpp"

#include <algorithm>

namespace crowddrone::agg {

Action majority_winner(const std::array<double, action_count>& tallies, Action counted) {
  const double best = *std::max_element(tallies.begin(), tallies.end());
  if (tied(tallies[index(counted)], best)) return counted;
  for (Action a : {Action::forward, Action::left, Action::right, Action::backward})
    if (tied(tallies[index(a)], best)) return a;
  return counted;  // unreachable: the best is tied with itself
}

void RealTimeMajority::advance(double t_s, DecisionSink&) {
  t_s_ = t_s;
  boundaries_.advance(t_s, [&](double T_s) {
    window_.expire(T_s);
    window_.recalculate_weights(params_.alpha);  // Eq. 6 at T = i * d
  });
  window_.expire(t_s);
}

void RealTimeMajority::vote(double t_s, MemberId member, Action action, DecisionSink& out) {
  advance(t_s, out);
  window_.add(t_s, member, action);
  out.decide(t_s, decision_of(majority_winner(window_.weighted(), action)));  // Eq. 7
}

void RealTimeMajority::leave(double t_s, MemberId member, DecisionSink& out) {
  advance(t_s, out);
  window_.leave(member);
}

Snapshot RealTimeMajority::snapshot() const { return snapshot_of(name(), t_s_, window_); }

}  // namespace crowddrone::agg
