// Naive reference aggregators, written straight from the equations.
//
// Every decision and every recalculation rescans the whole history of votes
// received so far: no window structure, no incremental tally. Slow on
// purpose, so that the fast aggregators in aggregators/ can be checked
// against it (as SQLite checks its bit vector against a plain array).
#pragma once

#include <array>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "aggregators/aggregator.hpp"

namespace crowddrone::ref {

using agg::Action;
using agg::Decision;
using agg::MemberId;

struct TimedDecision {
  double t_s;
  Decision d;
  friend bool operator==(const TimedDecision&, const TimedDecision&) = default;
};

class Reference {
 public:
  /// name: mob, leader, majority, borda, weighted-borda or kemeny (those of has_reference).
  /// Throws std::invalid_argument for another name.
  Reference(std::string_view name, agg::Params p);

  /// Whether a naive reference exists for the aggregator called `name`.
  static bool has_reference(std::string_view name);

  void vote(double t_s, MemberId m, Action a, std::vector<TimedDecision>& out);
  void leave(double t_s, MemberId m, std::vector<TimedDecision>& out);
  void advance(double t_s, std::vector<TimedDecision>& out);

  /// Weight in force for a member that has voted; nullopt for one that has not.
  std::optional<double> weight(MemberId m) const;
  std::optional<MemberId> leader() const { return leader_; }

 private:
  struct Event {
    double t_s;
    MemberId m;
    Action a;
    bool leave;
  };
  enum class Kind { mob, leader, majority, borda, weighted_borda, kemeny };
  static std::optional<Kind> kind_of(std::string_view name);

  void boundary(double T_s, std::vector<TimedDecision>& out);
  void majority_boundary(double T_s);
  void leader_boundary(double T_s, std::vector<TimedDecision>& out);
  Decision majority_decision(double t_s, Action counted) const;
  Decision borda_decision(double t_s) const;
  Decision kemeny_decision(double t_s) const;

  // Rescans of the history.
  // Rescans of the whole history, one pass each; results indexed by member.
  std::vector<MemberId> voters_in_order() const;
  std::vector<bool> connected() const;
  std::vector<std::optional<Action>> latest_votes_in_window(double T_s) const;
  std::vector<std::array<int, 4>> counts_in_window(double T_s) const;

  Kind kind_;
  agg::Params p_;
  std::vector<Event> history_;
  std::vector<std::optional<double>> weights_;  // by member; set at first vote
  std::optional<MemberId> leader_;
  long next_boundary_ = 1;
};

}  // namespace crowddrone::ref
