// `crowddrone aggregate`: one aggregator over a vote stream.
//
// Input: JSON Lines on stdin, one vote a line, in time order:
//   {"t": 1.25, "worker": "w1", "action": "forward"}
// and, to replay a departure, {"t": 3.0, "worker": "w1", "type": "leave"}.
// Output: one JSON line per decision, in time order: {"t": 1.25, "linear": 1, "angular": 0}.
// A bad line is reported on stderr with its number and skipped; the exit
// status is 1 when any line was bad, 2 for a usage error, 0 otherwise.
#include <cmath>
#include <cstdio>
#include <iostream>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>
#include <unordered_map>

#include "aggregators/aggregator.hpp"
#include "server/cli/cli.hpp"

namespace crowddrone::server {

namespace {

constexpr OptionSpec aggregate_options[] = {
    {"aggregator", "NAME", "mob, leader, majority, borda or weighted-borda (required)"},
    {"window", "S", "election window d in seconds (default 2)"},
    {"alpha", "A", "weight decay, in [0, 1] (default 0.94)"},
    {"w0", "W", "initial weight of a member (default 0.5)"},
    {"help", "", "this text"},
};

constexpr std::size_t max_line_bytes = std::size_t{64} * 1024;

class StdoutSink final : public agg::DecisionSink {
 public:
  void decide(double t_s, agg::Decision d) override {
    const nlohmann::json line = {{"t", t_s}, {"linear", d.linear}, {"angular", d.angular}};
    std::string text = line.dump();
    text += '\n';
    std::fwrite(text.data(), 1, text.size(), stdout);
  }
};

struct Input {
  double t_s = 0;
  std::string worker;
  bool leave = false;
  agg::Action action = agg::Action::forward;
};

// Parses one line; returns an error message, or empty when `in` is filled.
std::string parse_line(const std::string& line, Input& in) {
  if (line.size() > max_line_bytes) return "line longer than 64 KiB";
  const nlohmann::json j = nlohmann::json::parse(line, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) return "invalid JSON";
  if (!j.is_object()) return "expected a JSON object";
  const auto t = j.find("t");
  if (t == j.end()) return "missing field 't'";
  if (!t->is_number()) return "field 't' must be a number";
  in.t_s = t->get<double>();
  if (!std::isfinite(in.t_s) || in.t_s < 0) return "field 't' must be a finite number >= 0";
  const auto worker = j.find("worker");
  if (worker == j.end()) return "missing field 'worker'";
  if (!worker->is_string()) return "field 'worker' must be a string";
  in.worker = worker->get<std::string>();
  std::string type = "vote";
  if (const auto ty = j.find("type"); ty != j.end()) {
    if (!ty->is_string()) return "field 'type' must be a string";
    type = ty->get<std::string>();
  }
  if (type == "leave") {
    in.leave = true;
    return {};
  }
  if (type != "vote") return "unknown type '" + type + "' (expected vote or leave)";
  in.leave = false;
  const auto action = j.find("action");
  if (action == j.end()) return "missing field 'action'";
  if (!action->is_string()) return "field 'action' must be a string";
  const auto parsed = agg::parse_action(action->get<std::string>());
  if (!parsed)
    return "unknown action '" + action->get<std::string>() +
           "' (expected forward, backward, left or right)";
  in.action = *parsed;
  return {};
}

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
  std::unordered_map<std::string, agg::MemberId> members;
  std::string line;
  std::size_t line_no = 0, bad = 0;
  double last_t = 0;
  Input in;
  while (std::getline(std::cin, line)) {
    ++line_no;
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;  // blank
    std::string error = parse_line(line, in);
    if (error.empty() && in.t_s < last_t)
      error = "time goes backwards (" + nlohmann::json(in.t_s).dump() + " after " +
              nlohmann::json(last_t).dump() + ")";
    if (!error.empty()) {
      std::cerr << "line " << line_no << ": " << error << "; skipped\n";
      ++bad;
      continue;
    }
    last_t = in.t_s;
    auto [it, inserted] =
        members.try_emplace(in.worker, static_cast<agg::MemberId>(members.size()));
    if (in.leave)
      aggregator->leave(in.t_s, it->second, sink);
    else
      aggregator->vote(in.t_s, it->second, in.action, sink);
  }
  std::fflush(stdout);
  if (bad > 0) {
    std::cerr << "crowddrone aggregate: " << bad << " of " << line_no << " lines were bad\n";
    return 1;
  }
  return 0;
}

}  // namespace crowddrone::server
