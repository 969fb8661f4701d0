// Mob (Legion; paper section 4.1.1): every vote is immediately the decision.
#pragma once

#include "aggregators/aggregator.hpp"
#include "aggregators/latest_votes.hpp"

namespace crowddrone::agg {

class Mob final : public Aggregator {
 public:
  explicit Mob(const Params& p) : window_(p.window_s, 1.0) {}

  void advance(double t_s, DecisionSink& out) override;
  void vote(double t_s, MemberId member, Action action, DecisionSink& out) override;
  void leave(double t_s, MemberId member, DecisionSink& out) override;
  Snapshot snapshot() const override;
  std::string_view name() const override { return "mob"; }

 private:
  LatestVotes window_;  // only for the snapshot's tallies
  double t_s_ = 0.0;
};

}  // namespace crowddrone::agg
