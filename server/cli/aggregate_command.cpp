// `crowddrone aggregate`: one aggregator over a vote stream.
//
// Input: JSON Lines on stdin, one vote a line, in time order:
//   {"t": 1.25, "worker": "w1", "action": "forward"}
// and, to replay a departure, {"t": 3.0, "worker": "w1", "type": "leave"}
// (read by vote_lines.hpp).
// Output: one JSON line per decision, in time order: {"t": 1.25, "linear": 1, "angular": 0}.
// A bad line is reported on stderr with its number and skipped; the exit
// status is 1 when any line was bad, 2 for a usage error, 0 otherwise.
#include <cstdio>
#include <iostream>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>

#include "aggregators/aggregator.hpp"
#include "server/cli/cli.hpp"
#include "server/cli/vote_lines.hpp"

namespace crowddrone::server {

namespace {

constexpr OptionSpec aggregate_options[] = {
    {"aggregator", "NAME", "mob, leader, majority, borda, weighted-borda or kemeny (required)"},
    {"window", "S", "election window d in seconds (default 2)"},
    {"alpha", "A", "weight decay, in [0, 1] (default 0.94)"},
    {"w0", "W", "initial weight of a member (default 0.5)"},
    {"help", "", "this text"},
};

class StdoutSink final : public agg::DecisionSink {
 public:
  void decide(double t_s, agg::Decision d) override {
    const nlohmann::json line = {{"t", t_s}, {"linear", d.linear}, {"angular", d.angular}};
    std::string text = line.dump();
    text += '\n';
    std::fwrite(text.data(), 1, text.size(), stdout);
  }
};

}  // namespace

int aggregate_command(std::span<const std::string> args) {
  const Options opts(args, aggregate_options);
  if (opts.has("help")) {
    std::cout << "Usage: crowddrone aggregate --aggregator NAME [--window S] [--alpha A] [--w0 W]\n"
                 "Reads votes as JSON Lines on stdin, {\"t\": 1.25, \"worker\": \"w1\", "
                 "\"action\": \"forward\"},\nin time order, and writes one JSON line per "
                 "decision, {\"t\": 1.25, \"linear\": 1, \"angular\": 0}.\n\n"
              << describe(aggregate_options);
    return 0;
  }
  const agg::Params defaults;
  agg::Params params{opts.number("window", defaults.window_s), opts.number("alpha", defaults.alpha),
                     opts.number("w0", defaults.w0)};
  std::unique_ptr<agg::Aggregator> aggregator;
  try {
    aggregator = agg::make_aggregator(opts.required("aggregator"), params);
  } catch (const std::invalid_argument& e) {
    throw UsageError(e.what());
  }

  StdoutSink sink;
  const VoteLinesRead read =
      read_vote_lines(std::cin, *aggregator, max_vote_time_s(params), sink, std::cerr);
  std::fflush(stdout);
  if (read.bad > 0) {
    std::cerr << "crowddrone aggregate: " << read.bad << " of " << read.lines
              << " lines were bad\n";
    return 1;
  }
  return 0;
}

}  // namespace crowddrone::server
