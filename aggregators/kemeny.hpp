// Real-Time Kemeny: the aggregator the original CrowdDrone code swapped in
// (realtime_kemeny_full). Each member's latest vote in the window becomes two
// rankings, one over the linear candidates (forward, none, backward) and one
// over the angular candidates (left, none, right), from the original code's
// rank tables (lower is preferred):
//
//   a vote for the component's first candidate   <0, 0.9, 2>
//   a vote for its third candidate               <2, 0.9, 0>
//   a vote on the other component                <2, 1.9, 2>
//
// Each component's consensus is the strict ranking (a permutation of position
// numbers 0, 1, 2 given to the candidates in order) with the least total
// Kendall tau distance to the members' rankings; a pair counts 1 when the two
// order it strictly opposite ways, 0 when either ties it. Ties between
// permutations go to the smaller largest single-member distance, then to the
// smaller largest rank any member gives the permutation's top candidate, then
// to the first permutation in lexicographic order. The component's action is
// that top candidate; with no member voting, no motion. Like Borda, it decides
// at every vote.
#pragma once

#include "aggregators/aggregator.hpp"
#include "aggregators/latest_votes.hpp"

namespace crowddrone::agg {

class RealTimeKemeny final : public Aggregator {
 public:
  explicit RealTimeKemeny(const Params& p) : window_(p.window_s, 1.0) {}

  void advance(double t_s, DecisionSink& out) override;
  void vote(double t_s, MemberId member, Action action, DecisionSink& out) override;
  void leave(double t_s, MemberId member, DecisionSink& out) override;
  Snapshot snapshot() const override;
  std::string_view name() const override { return "kemeny"; }

 private:
  LatestVotes window_;
  double t_s_ = 0.0;
};

/// One component from the number of members whose ranking puts its first
/// candidate first (`first`), its third first (`third`), and who voted on the
/// other component (`other`): +1 for the first candidate, -1 for the third, 0
/// for none.
int kemeny_component(int first, int third, int other);

/// Both components from the counts of members' latest votes (forward,
/// backward, left, right).
Decision kemeny_winner(const std::array<int, action_count>& counts);

}  // namespace crowddrone::agg
