// The aggregation contract (DESIGN.md, "Aggregation semantics").
//
// An aggregator turns a time-ordered stream of votes into a stream of
// decisions. It owns no clock: every call passes the run time t in seconds,
// and t never decreases from one call to the next. It does no I/O, starts no
// thread and, once every member has been seen and the window's buffers have
// grown to the crowd's rate, allocates nothing per vote.
//
// Recalculations happen at the boundaries T_i = i * window, i = 1, 2, ...
// A call at time t first applies every boundary T_i <= t not yet applied, in
// order, using the votes received so far; then it counts its own input.
//
// Members are dense indices chosen by the caller (the first worker seen is 0,
// and so on); an index may be first used at any time (a late joiner).
#pragma once

#include <algorithm>
#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "aggregators/action.hpp"

namespace crowddrone::agg {

using MemberId = std::uint32_t;

struct Params {
  double window_s = 2.0;  ///< election duration d, seconds, in [0.01, 600]
  double alpha = 0.94;    ///< historical decay of weights, in [0, 1]
  double w0 = 0.5;        ///< initial weight of a member, in [0, 1e6]
};

/// The one check of these ranges (the configuration and every command use it):
/// empty when valid, else "field: expected a number in [lo, hi]".
std::string validate(const Params& p);

/// Receives the decisions an aggregator makes, in time order.
class DecisionSink {
 public:
  virtual void decide(double t_s, Decision d) = 0;

 protected:
  ~DecisionSink() = default;
};

/// What an aggregator shows the dashboard and the log; built on demand, not per vote.
struct Snapshot {
  struct Member {
    MemberId id = 0;
    double weight = 0.0;  ///< weight in force (Mob and Borda: 1)
    bool connected = true;
    bool has_vote_in_window = false;
  };
  std::string aggregator;
  double t_s = 0.0;                ///< time of the last call
  std::optional<MemberId> leader;  ///< Leader only
  std::array<int, action_count>
      counts{};  ///< members whose latest vote in the window is each action
  std::array<double, action_count> weighted{};  ///< the same, summed by weight
  std::vector<Member> members;                  ///< every member seen so far, by id
};

class Aggregator {
 public:
  virtual ~Aggregator() = default;

  /// Applies every boundary T_i <= t; decisions made there go to `out`.
  virtual void advance(double t_s, DecisionSink& out) = 0;

  /// Counts a vote of `member` at time t (after advance(t)); decisions go to `out`.
  virtual void vote(double t_s, MemberId member, Action action, DecisionSink& out) = 0;

  /// The member disconnected: their votes stop counting and their weight is
  /// frozen until they vote again (a returning worker keeps their weight).
  virtual void leave(double t_s, MemberId member, DecisionSink& out) = 0;

  virtual Snapshot snapshot() const = 0;
  virtual std::string_view name() const = 0;
};

/// The names make_aggregator accepts, in a stable order.
std::span<const std::string_view> aggregator_names();

/// Builds an aggregator by name. Throws std::invalid_argument naming the valid
/// names for an unknown one, and saying what is wrong for invalid parameters.
std::unique_ptr<Aggregator> make_aggregator(std::string_view name, const Params& params = {});

/// Scores or weights within a relative 1e-9 of each other count as tied, so
/// that the order of floating-point sums never decides a vote.
inline bool tied(double a, double b) {
  const double scale = std::max(a < 0 ? -a : a, b < 0 ? -b : b);
  const double diff = a > b ? a - b : b - a;
  return diff <= 1e-9 * scale;
}

/// Tie rule of one Real-Time Borda component (DESIGN.md): both opposite
/// motions best -> 0 (a divided crowd); else a best motion wins, even when
/// tied with no-motion (a UAV should keep moving); else 0.
inline int borda_component(double positive, double none, double negative) {
  const double best = std::max({positive, none, negative});
  const bool pos = tied(positive, best);
  const bool neg = tied(negative, best);
  if (pos && neg) return 0;
  if (pos) return 1;
  if (neg) return -1;
  return 0;
}

}  // namespace crowddrone::agg
