// What a run produces: votes, decisions, trajectory samples and events. The
// arena reports each record to an observer as it happens; RunLog keeps them
// all in memory (headless runs, metrics); the live server's store writes
// them to SQLite. Metrics are computed from these records alone, so they can
// be recomputed from any stored log.
#pragma once

#include <string>
#include <vector>

#include "aggregators/aggregator.hpp"
#include "sim/geometry.hpp"
#include "sim/run_records.hpp"

namespace crowddrone::sim {

struct Event {
  double t_s = 0;
  EventKind kind = EventKind::ring_passed;
  int index = 0;     ///< ring id, trigger number (0-based), or member id
  std::string data;  ///< details as a JSON object
};

class ArenaObserver {
 public:
  virtual void on_vote(const VoteRecord&) {}
  virtual void on_decision(const DecisionRecord&) {}
  virtual void on_sample(const Sample&) {}
  virtual void on_event(const Event&) {}
  /// The aggregator's snapshot, once per `ArenaConfig::weights_every_s`.
  virtual void on_weights(double /*t_s*/, const agg::Snapshot&) {}

 protected:
  ~ArenaObserver() = default;
};

/// Every record of one run, in time order.
struct RunLog final : ArenaObserver {
  std::vector<VoteRecord> votes;
  std::vector<DecisionRecord> decisions;
  std::vector<Sample> samples;
  std::vector<Event> events;

  void on_vote(const VoteRecord& v) override { votes.push_back(v); }
  void on_decision(const DecisionRecord& d) override { decisions.push_back(d); }
  void on_sample(const Sample& s) override { samples.push_back(s); }
  void on_event(const Event& e) override { events.push_back(e); }
};

}  // namespace crowddrone::sim
