// A run's parameters as `runs.params` stores them, written and read in one
// place: the aggregator's parameters, the arena's settings that shape a run,
// the crowd, and whatever else the caller records (`extra`: an evaluation's
// repeat and malicious fraction, say).
//
// Workload: one encode per run (begin_run), one decode per run read back
// (report, replay). Old logs must keep decoding: the keys below are the ones
// every CrowdDrone log has written since the schema's version 1.
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <string_view>

#include "aggregators/aggregator.hpp"
#include "sim/arena.hpp"

namespace crowddrone::server {

struct RunParams {
  agg::Params params;      ///< window_s, alpha, w0
  sim::ArenaConfig arena;  ///< hold_s, max_speed_mps, max_yaw_rate_rps, dt_s, sample_hz are stored
  std::string crowd;       ///< the bots, as written: "optimal:5,malicious:1" (may be empty)
  nlohmann::json extra = nlohmann::json::object();  ///< more keys, written after the named ones
};

/// A JSON object with keys window_s, alpha, w0, hold_s, max_speed_mps,
/// max_yaw_rate_rps, dt_s, sample_hz, crowd (in that order), then the keys of
/// `extra` (an object; a key that repeats a named one is not written, the
/// named value wins). Doubles are written so that they read back bit for bit;
/// a non-finite one is written as null (JSON has no NaN) and reads back as
/// the default.
std::string encode(const RunParams& p);

/// The inverse of encode, for any text: every key missing, or not of its
/// type (a number; crowd a string), takes its default (agg::Params{},
/// sim::ArenaConfig{}, ""); text that is not a JSON object gives all the
/// defaults. Keys other than the named ones land in `extra`. Never throws.
RunParams decode(std::string_view json);

}  // namespace crowddrone::server
