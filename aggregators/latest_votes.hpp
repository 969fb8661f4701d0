// Incremental tallies of every member's latest vote in the window (Eq. 4-5).
//
// Workload: one add() per vote, one expire() per vote or boundary, and at
// each boundary one pass over the members who have a vote in the window.
// Votes enter at add() and leave when expire() passes them, so the cost of a
// vote does not depend on how many members the crowd has.
//
// Invariants (checked by check_invariants() in tests):
//  1. counts_[a] is the number of members with in_window and latest == a.
//  2. weighted_[a] is the sum of their weights, up to rounding; it is
//     recomputed exactly at every recalculation and is 0 when counts_[a] is 0.
//  3. A member is in_window iff their latest vote has time > t - window for
//     the t of the last expire(), and they have not left since it.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "aggregators/action.hpp"
#include "aggregators/aggregator.hpp"
#include "aggregators/ring_buffer.hpp"

namespace crowddrone::agg {

class LatestVotes {
 public:
  LatestVotes(double window_s, double w0) : window_s_(window_s), w0_(w0) {}

  /// Drops votes with time <= t - window. t must not decrease between calls.
  void expire(double t_s);

  /// Counts a vote at t (call expire(t) first). A new member starts at w0.
  void add(double t_s, MemberId member, Action action);

  /// The member left: their latest vote stops counting until they vote again.
  void leave(MemberId member);

  /// Eq. 6 for every member with a latest vote in the window:
  /// w <- alpha * w + (1 - alpha) * |votedFor(T, latest)| / sum |votedFor(T, .)|.
  /// Members with no vote in the window keep their weight. Call expire(T) first.
  void recalculate_weights(double alpha);

  const std::array<int, action_count>& counts() const { return counts_; }
  const std::array<double, action_count>& weighted() const { return weighted_; }
  int active() const { return counts_[0] + counts_[1] + counts_[2] + counts_[3]; }

  std::size_t member_count() const { return members_.size(); }
  double weight(MemberId m) const { return members_[m].weight; }
  bool known(MemberId m) const { return m < members_.size() && members_[m].known; }
  bool connected(MemberId m) const { return members_[m].connected; }
  bool in_window(MemberId m) const { return members_[m].in_window; }

  /// Asserts the invariants above by a rescan; for tests. Returns false on a breach.
  bool check_invariants() const;

 private:
  struct Member {
    std::uint64_t latest_seq = 0;
    double weight = 0.0;
    Action latest = Action::forward;
    bool known = false;
    bool in_window = false;
    bool connected = true;
  };
  struct Entry {
    double t_s;
    std::uint64_t seq;
    MemberId member;
  };

  void count(const Member& m, int sign);

  double window_s_;
  double w0_;
  std::uint64_t next_seq_ = 1;
  std::vector<Member> members_;
  RingBuffer<Entry> fifo_;  // every vote not yet expired, oldest first
  std::array<int, action_count> counts_{};
  std::array<double, action_count> weighted_{};
};

}  // namespace crowddrone::agg

namespace crowddrone::agg {

/// The snapshot of an aggregator whose state is a LatestVotes window.
Snapshot snapshot_of(std::string_view name, double t_s, const LatestVotes& window);

}  // namespace crowddrone::agg
