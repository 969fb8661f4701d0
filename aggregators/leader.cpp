#include "aggregators/leader.hpp"

#include <cmath>

namespace crowddrone::agg {

namespace {

using Vec4 = std::array<double, action_count>;

// A member's action vector: their counts in the window, normalised to unit length.
Vec4 unit(const std::array<int, action_count>& counts) {
  double sq = 0.0;
  for (int c : counts) sq += static_cast<double>(c) * c;
  const double inv = 1.0 / std::sqrt(sq);
  return {counts[0] * inv, counts[1] * inv, counts[2] * inv, counts[3] * inv};
}

}  // namespace

int Leader::total(const Member& m) const {
  return m.counts[0] + m.counts[1] + m.counts[2] + m.counts[3];
}

void Leader::uncount(MemberId id, Action a) {
  Member& m = members_[id];
  m.counts[index(a)] -= 1;
  if (total(m) != 0) return;
  // Swap-remove from the active list.
  const MemberId last = active_.back();
  active_[m.active_pos] = last;
  members_[last].active_pos = m.active_pos;
  active_.pop_back();
}

void Leader::expire(double cutoff_s) {
  while (!fifo_.empty() && fifo_.front().t_s <= cutoff_s) {
    const Entry e = fifo_.front();
    fifo_.pop_front();
    if (members_[e.member].epoch == e.epoch) uncount(e.member, e.action);
  }
}

void Leader::boundary(double T_s, DecisionSink& out) {
  expire(T_s - params_.window_s);

  // The crowd vector: the normalised sum of the members' unit vectors.
  Vec4 crowd{};
  for (MemberId id : active_) {
    const Vec4 u = unit(members_[id].counts);
    for (std::size_t k = 0; k < action_count; ++k) crowd[k] += u[k];
  }
  double norm = 0.0;
  for (double c : crowd) norm += c * c;
  norm = std::sqrt(norm);
  if (norm > 0.0)
    for (double& c : crowd) c /= norm;

  // Decay every connected member towards their agreement (0 without votes).
  double best = -1.0;
  for (MemberId id : voters_) {
    Member& m = members_[id];
    if (!m.connected) continue;
    double agreement = 0.0;
    if (total(m) > 0) {
      const Vec4 u = unit(m.counts);
      for (std::size_t k = 0; k < action_count; ++k) agreement += u[k] * crowd[k];
    }
    m.weight = params_.alpha * m.weight + (1.0 - params_.alpha) * agreement;
    best = std::max(best, m.weight);
  }

  // Election: the largest weight; a tie keeps the incumbent, else the earliest voter.
  std::optional<MemberId> elected;
  if (leader_ && members_[*leader_].connected && tied(members_[*leader_].weight, best)) {
    elected = leader_;
  } else {
    for (MemberId id : voters_) {
      if (members_[id].connected && tied(members_[id].weight, best)) {
        elected = id;
        break;
      }
    }
  }
  const bool changed = elected != leader_;
  leader_ = elected;
  if (changed && leader_ && total(members_[*leader_]) > 0)
    out.decide(T_s, decision_of(members_[*leader_].latest));
}

void Leader::advance(double t_s, DecisionSink& out) {
  t_s_ = t_s;
  boundaries_.advance(t_s, [&](double T_s) { boundary(T_s, out); });
  expire(t_s - params_.window_s);
}

void Leader::vote(double t_s, MemberId id, Action action, DecisionSink& out) {
  advance(t_s, out);
  if (id >= members_.size()) members_.resize(id + 1);
  Member& m = members_[id];
  if (!m.known) {
    m.known = true;
    m.weight = params_.w0;
    voters_.push_back(id);
  }
  m.connected = true;
  if (total(m) == 0) {
    m.active_pos = static_cast<std::uint32_t>(active_.size());
    active_.push_back(id);
  }
  m.counts[index(action)] += 1;
  m.latest = action;
  fifo_.push_back({t_s, id, m.epoch, action});
  if (leader_ == id) out.decide(t_s, decision_of(action));
}

void Leader::leave(double t_s, MemberId id, DecisionSink& out) {
  advance(t_s, out);
  if (id >= members_.size() || !members_[id].known) return;
  Member& m = members_[id];
  for (Action a : all_actions)
    while (m.counts[index(a)] > 0) uncount(id, a);
  m.epoch += 1;
  m.connected = false;
  if (leader_ == id) leader_.reset();
}

Snapshot Leader::snapshot() const {
  Snapshot s;
  s.aggregator = std::string(name());
  s.t_s = t_s_;
  s.leader = leader_;
  for (MemberId id = 0; id < members_.size(); ++id) {
    const Member& m = members_[id];
    if (!m.known) continue;
    for (std::size_t a = 0; a < action_count; ++a) {
      s.counts[a] += m.counts[a];
      s.weighted[a] += m.counts[a] * m.weight;
    }
    s.members.push_back({id, m.weight, m.connected, total(m) > 0});
  }
  return s;
}

}  // namespace crowddrone::agg
