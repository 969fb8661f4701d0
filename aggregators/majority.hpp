// Real-Time Majority (paper section 4.1.3, Eq. 4-7).
#pragma once

#include "aggregators/aggregator.hpp"
#include "aggregators/boundaries.hpp"
#include "aggregators/latest_votes.hpp"

namespace crowddrone::agg {

class RealTimeMajority final : public Aggregator {
 public:
  explicit RealTimeMajority(const Params& p)
      : params_(p), boundaries_(p.window_s), window_(p.window_s, p.w0) {}

  void advance(double t_s, DecisionSink& out) override;
  void vote(double t_s, MemberId member, Action action, DecisionSink& out) override;
  void leave(double t_s, MemberId member, DecisionSink& out) override;
  Snapshot snapshot() const override;
  std::string_view name() const override { return "majority"; }

 private:
  Params params_;
  Boundaries boundaries_;
  LatestVotes window_;
  double t_s_ = 0.0;
};

/// Eq. 7's argmax over weighted tallies with the contract's tie rule: the
/// counted vote's action if it is among the best, else the first of forward,
/// left, right, backward among the best.
Action majority_winner(const std::array<double, action_count>& tallies, Action counted);

}  // namespace crowddrone::agg
