#include "aggregators/latest_votes.hpp"

#include <cmath>

namespace crowddrone::agg {

void LatestVotes::count(const Member& m, int sign) {
  const std::size_t a = index(m.latest);
  counts_[a] += sign;
  weighted_[a] = counts_[a] == 0 ? 0.0 : weighted_[a] + sign * m.weight;
}

void LatestVotes::expire(double t_s) {
  const double cutoff = t_s - window_s_;
  while (!fifo_.empty() && fifo_.front().t_s <= cutoff) {
    const Entry e = fifo_.front();
    fifo_.pop_front();
    Member& m = members_[e.member];
    if (m.latest_seq == e.seq && m.in_window) {
      count(m, -1);
      m.in_window = false;
    }
  }
}

void LatestVotes::add(double t_s, MemberId member, Action action) {
  if (member >= members_.size()) members_.resize(member + 1);
  Member& m = members_[member];
  if (!m.known) {
    m.known = true;
    m.weight = w0_;
  }
  if (m.in_window) count(m, -1);
  m.latest = action;
  m.latest_seq = next_seq_++;
  m.in_window = true;
  m.connected = true;
  count(m, +1);
  fifo_.push_back({t_s, m.latest_seq, member});
}

void LatestVotes::leave(MemberId member) {
  if (member >= members_.size()) return;
  Member& m = members_[member];
  if (m.in_window) count(m, -1);
  m.in_window = false;
  m.connected = false;
}

void LatestVotes::recalculate_weights(double alpha) {
  const int total = active();
  weighted_ = {};
  for (std::size_t i = 0; i < fifo_.size(); ++i) {
    const Entry& e = fifo_[i];
    Member& m = members_[e.member];
    if (m.latest_seq != e.seq || !m.in_window) continue;  // superseded or left
    const double agreement = static_cast<double>(counts_[index(m.latest)]) / total;
    m.weight = alpha * m.weight + (1.0 - alpha) * agreement;  // Eq. 6
    weighted_[index(m.latest)] += m.weight;
  }
}

bool LatestVotes::check_invariants() const {
  std::array<int, action_count> counts{};
  std::array<double, action_count> weighted{};
  for (const Member& m : members_) {
    if (!m.in_window) continue;
    counts[index(m.latest)] += 1;
    weighted[index(m.latest)] += m.weight;
  }
  for (std::size_t a = 0; a < action_count; ++a) {
    if (counts[a] != counts_[a]) return false;
    if (std::abs(weighted[a] - weighted_[a]) > 1e-9 * (1.0 + weighted[a])) return false;
  }
  return true;
}

}  // namespace crowddrone::agg

namespace crowddrone::agg {

Snapshot snapshot_of(std::string_view name, double t_s, const LatestVotes& window) {
  Snapshot s;
  s.aggregator = std::string(name);
  s.t_s = t_s;
  s.counts = window.counts();
  s.weighted = window.weighted();
  for (MemberId id = 0; id < window.member_count(); ++id) {
    if (!window.known(id)) continue;
    s.members.push_back({id, window.weight(id), window.connected(id), window.in_window(id)});
  }
  return s;
}

}  // namespace crowddrone::agg
