// Replays a stored run's votes, at their recorded times, through an
// aggregator in the simulator: a counterfactual view of one real crowd.
// With the run's own aggregator and seed a simulated run is reproduced bit
// for bit.
#pragma once

#include <functional>
#include <string>

#include "server/store/log_reader.hpp"
#include "sim/simulation.hpp"

namespace crowddrone::server {

/// The arena settings and aggregator parameters a stored run used (from its
/// params JSON; defaults for anything it lacks).
sim::SimulationSpec spec_of(const StoredRun& run);

/// Flies `run`'s recorded votes (and departures) through `aggregator`.
/// `each_step`, if given, sees the arena before every step (calibrate reads
/// what the crowd saw from it).
sim::SimulationResult replay(const StoredRun& run, const sim::Scenario& scenario,
                             const std::string& aggregator,
                             const std::function<void(const sim::Arena&)>& each_step = {});

}  // namespace crowddrone::server
