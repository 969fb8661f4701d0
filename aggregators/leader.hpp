// Leader (Legion, as implemented in the original CrowdDrone; paper section
// 4.1.2): at each boundary the member who agreed most with the crowd takes
// control until the next one.
//
// Workload: per vote, O(1) (a count enters the window; expired ones leave).
// Per boundary, one pass over the members with votes in the window (the crowd
// vector) and one over every connected member (decay and election).
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <vector>

#include "aggregators/aggregator.hpp"
#include "aggregators/boundaries.hpp"
#include "aggregators/ring_buffer.hpp"

namespace crowddrone::agg {

class Leader final : public Aggregator {
 public:
  explicit Leader(const Params& p) : params_(p), boundaries_(p.window_s) {}

  void advance(double t_s, DecisionSink& out) override;
  void vote(double t_s, MemberId member, Action action, DecisionSink& out) override;
  void leave(double t_s, MemberId member, DecisionSink& out) override;
  Snapshot snapshot() const override;
  std::string_view name() const override { return "leader"; }

 private:
  struct Member {
    std::array<int, action_count> counts{};  // votes in the window per action
    double weight = 0.0;
    std::uint32_t epoch = 0;       // bumped on leave: older window entries stop counting
    std::uint32_t active_pos = 0;  // index in active_ while any count > 0
    Action latest = Action::forward;
    bool known = false;
    bool connected = true;
  };
  struct Entry {
    double t_s;
    MemberId member;
    std::uint32_t epoch;
    Action action;
  };

  void expire(double cutoff_s);
  void uncount(MemberId id, Action a);
  void boundary(double T_s, DecisionSink& out);
  int total(const Member& m) const;

  Params params_;
  Boundaries boundaries_;
  std::vector<Member> members_;
  std::vector<MemberId> voters_;  // every member that has voted, in order of first vote
  std::vector<MemberId> active_;  // members with votes in the window
  RingBuffer<Entry> fifo_;
  std::optional<MemberId> leader_;
  double t_s_ = 0.0;
};

}  // namespace crowddrone::agg
