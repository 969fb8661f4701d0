#include "server/cli/vote_lines.hpp"

#include <cmath>
#include <istream>
#include <nlohmann/json.hpp>
#include <ostream>
#include <unordered_map>

namespace crowddrone::server {

std::string parse_vote_line(const std::string& line, VoteLine& in) {
  if (line.size() > max_vote_line_bytes) return "line longer than 64 KiB";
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

double max_vote_time_s(const agg::Params& params) { return 1e6 * params.window_s; }

VoteLinesRead read_vote_lines(std::istream& input, agg::Aggregator& aggregator, double max_t_s,
                              agg::DecisionSink& sink, std::ostream& errors) {
  VoteLinesRead read;
  std::unordered_map<std::string, agg::MemberId> members;
  std::string line;
  double last_t = 0;
  VoteLine in;
  while (std::getline(input, line)) {
    ++read.lines;
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;  // blank
    std::string error = parse_vote_line(line, in);
    if (error.empty() && in.t_s < last_t)
      error = "time goes backwards (" + nlohmann::json(in.t_s).dump() + " after " +
              nlohmann::json(last_t).dump() + ")";
    if (error.empty() && in.t_s > max_t_s)
      error = "field 't' must be at most " + nlohmann::json(max_t_s).dump() +
              " (a million election windows)";
    if (!error.empty()) {
      errors << "line " << read.lines << ": " << error << "; skipped\n";
      ++read.bad;
      continue;
    }
    last_t = in.t_s;
    auto [it, inserted] =
        members.try_emplace(in.worker, static_cast<agg::MemberId>(members.size()));
    if (in.leave)
      aggregator.leave(in.t_s, it->second, sink);
    else
      aggregator.vote(in.t_s, it->second, in.action, sink);
  }
  return read;
}

}  // namespace crowddrone::server
