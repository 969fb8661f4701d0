// Real-Time Borda (paper section 4.1.4, Eq. 8-10) and Weighted Borda, which
// multiplies each member's rankings by their Real-Time Majority weight.
#pragma once

#include "aggregators/aggregator.hpp"
#include "aggregators/boundaries.hpp"
#include "aggregators/latest_votes.hpp"

namespace crowddrone::agg {

class RealTimeBorda final : public Aggregator {
 public:
  RealTimeBorda(const Params& p, bool weighted)
      : params_(p),
        weighted_(weighted),
        boundaries_(p.window_s),
        window_(p.window_s, weighted ? p.w0 : 1.0) {}

  void advance(double t_s, DecisionSink& out) override;
  void vote(double t_s, MemberId member, Action action, DecisionSink& out) override;
  void leave(double t_s, MemberId member, DecisionSink& out) override;
  Snapshot snapshot() const override;
  std::string_view name() const override { return weighted_ ? "weighted-borda" : "borda"; }

 private:
  Params params_;
  bool weighted_;
  Boundaries boundaries_;
  LatestVotes window_;
  double t_s_ = 0.0;
};

/// Eq. 9-10 from per-action tallies (member counts, or weights summed per
/// action): forward ranks <<3,2,1>,<1,2,1>> and so on (Eq. 8), summed over the
/// window, then the best linear and the best angular candidate.
Decision borda_winner(const std::array<double, action_count>& tallies);

}  // namespace crowddrone::agg
