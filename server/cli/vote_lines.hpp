// The `aggregate` command's input: JSON Lines of votes, one a line in time
// order, {"t": 1.25, "worker": "w1", "action": "forward"}, and departures,
// {"t": 3.0, "worker": "w1", "type": "leave"}, read into an aggregator. Apart
// from the command so that tests and the fuzzer
// (tests/fuzz/aggregate_jsonl_fuzz.cpp) read a stream without a process.
#pragma once

#include <cstddef>
#include <iosfwd>
#include <string>

#include "aggregators/aggregator.hpp"

namespace crowddrone::server {

/// One line of the input.
struct VoteLine {
  double t_s = 0;  ///< finite, >= 0
  std::string worker;
  bool leave = false;  ///< a departure; otherwise a vote for `action`
  agg::Action action = agg::Action::forward;
};

/// Lines longer than this are bad (64 KiB).
inline constexpr std::size_t max_vote_line_bytes = std::size_t{64} * 1024;

/// Parses one line; returns what is wrong with it, or "" when `out` is filled.
std::string parse_vote_line(const std::string& line, VoteLine& out);

/// The latest time a line may have, for an aggregator with `params`: an
/// aggregator holds every election up to a line's time, one per window, so
/// the reader allows a million of them (23 days at the default 2 s window)
/// and a line at t = 1e300 is a bad line rather than a command that never ends.
double max_vote_time_s(const agg::Params& params);

struct VoteLinesRead {
  std::size_t lines = 0;  ///< every line read, blank ones included
  std::size_t bad = 0;    ///< lines reported and skipped
};

/// Reads `in` to its end and feeds every good line to `aggregator`, whose
/// decisions go to `sink`; workers become members 0, 1, ... in the order they
/// first appear. Blank lines are skipped; a bad line, one whose time goes
/// backwards or one later than `max_t_s` is reported on `errors` ("line 3:
/// invalid JSON; skipped") and skipped.
VoteLinesRead read_vote_lines(std::istream& in, agg::Aggregator& aggregator, double max_t_s,
                              agg::DecisionSink& sink, std::ostream& errors);

}  // namespace crowddrone::server
