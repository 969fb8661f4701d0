#include "aggregators/mob.hpp"

namespace crowddrone::agg {

void Mob::advance(double t_s, DecisionSink&) {
  t_s_ = t_s;
  window_.expire(t_s);
}

void Mob::vote(double t_s, MemberId member, Action action, DecisionSink& out) {
  advance(t_s, out);
  window_.add(t_s, member, action);
  out.decide(t_s, decision_of(action));
}

void Mob::leave(double t_s, MemberId member, DecisionSink& out) {
  advance(t_s, out);
  window_.leave(member);
}

Snapshot Mob::snapshot() const { return snapshot_of(name(), t_s_, window_); }

}  // namespace crowddrone::agg
