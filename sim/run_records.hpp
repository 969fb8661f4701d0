// The records of a run that carry no free-form data: votes, decisions,
// trajectory samples, and the kinds of events (run_log.hpp has the events
// themselves and the observer). Split out so that code drawing votes and
// decisions need not see the rest.
#pragma once

#include <string_view>

#include "aggregators/aggregator.hpp"
#include "sim/geometry.hpp"

namespace crowddrone::sim {

struct VoteRecord {
  double t_s = 0;
  agg::MemberId member = 0;
  agg::Action action = agg::Action::forward;
};

struct DecisionRecord {
  double t_s = 0;
  agg::Decision decision;
};

/// The drone at one instant, with the command it was executing.
struct Sample {
  double t_s = 0;
  Vec3 position_m;
  double yaw_rad = 0;
  Vec3 velocity_mps;
  double yaw_rate_rps = 0;
  agg::Decision executed;  ///< the decision being executed ({0,0} when none)
  bool executing = false;  ///< false when no decision is in force (none yet, or hold expired)
};

enum class EventKind { ring_passed, wall_spawned, goal_reached, collision, member_left };

std::string_view to_string(EventKind k);

}  // namespace crowddrone::sim
