// A headless run: an arena and a crowd of bots stepped as fast as the machine
// allows, until the duration has passed or the scenario's rules end the run
// (the blocked path's goal).
#pragma once

#include <string>
#include <vector>

#include "sim/arena.hpp"
#include "sim/bots.hpp"
#include "sim/metrics.hpp"

namespace crowddrone::sim {

struct SimulationSpec {
  std::string aggregator = "borda";
  agg::Params params;
  std::vector<BotKind> crowd;
  HumanModel human;  ///< what the crowd's human members follow
  double duration_s = 300;
  ArenaConfig arena;  ///< arena.seed also seeds the crowd
};

struct SimulationResult {
  RunLog log;
  Metrics metrics;
  double simulated_s = 0;  ///< run time reached (less than the duration if the goal ended it)
  bool finished = false;   ///< the scenario's rules ended the run (DBP goal)
};

/// Runs one simulation. `also`, if given, sees every record as it happens.
/// Throws std::invalid_argument for an unknown aggregator or bad parameters.
SimulationResult simulate(const Scenario& scenario, const SimulationSpec& spec,
                          ArenaObserver* also = nullptr);

}  // namespace crowddrone::sim
