#include "sim/metrics.hpp"

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <set>

#include "sim/scenario_rules.hpp"

namespace crowddrone::sim {

namespace {

// Time executed with linear 0 and with (0, 0), counting no decision as both,
// from the decisions and the hold rule over [0, duration].
void executed_time(const RunLog& log, double hold_s, double duration_s, double& stationary,
                   double& inaction) {
  double covered = 0;
  stationary = inaction = 0;
  const auto& d = log.decisions;
  for (std::size_t i = 0; i < d.size(); ++i) {
    const double start = std::min(d[i].t_s, duration_s);
    double end = std::min(start + hold_s, duration_s);
    if (i + 1 < d.size()) end = std::min(end, d[i + 1].t_s);
    if (end <= start) continue;
    covered += end - start;
    if (d[i].decision.linear == 0) stationary += end - start;
    if (d[i].decision == agg::Decision{0, 0}) inaction += end - start;
  }
  stationary += duration_s - covered;
  inaction += duration_s - covered;
}

// Time-weighted mean of the distance to the path (trapezoid over the samples).
std::optional<double> positional_error(const Scenario& s, const RunLog& log) {
  if (log.samples.size() < 2) return std::nullopt;
  const std::vector<Vec2> path = s.optimal_path();
  const bool closed = s.optimal_path_closed();
  double area = 0, span = 0;
  double prev = distance_to_polyline(log.samples[0].position_m.xy(), path, closed);
  for (std::size_t i = 1; i < log.samples.size(); ++i) {
    const double d = distance_to_polyline(log.samples[i].position_m.xy(), path, closed);
    const double dt = log.samples[i].t_s - log.samples[i - 1].t_s;
    area += 0.5 * (prev + d) * dt;
    span += dt;
    prev = d;
  }
  if (span <= 0) return std::nullopt;
  return area / span;
}

}  // namespace

Metrics compute_metrics(const Scenario& scenario, double hold_s, double duration_s,
                        const RunLog& log) {
  Metrics m;
  m.duration_s = duration_s;
  m.votes = static_cast<int>(log.votes.size());
  m.decisions = static_cast<int>(log.decisions.size());
  std::set<agg::MemberId> voters;
  for (const VoteRecord& v : log.votes) voters.insert(v.member);
  m.voters = static_cast<int>(voters.size());
  const double minutes = duration_s / 60.0;

  std::vector<double> rings;
  for (const Event& e : log.events) {
    if (e.kind == EventKind::ring_passed) rings.push_back(e.t_s);
    if (e.kind == EventKind::collision) ++m.collisions;
    if (e.kind == EventKind::wall_spawned) ++m.walls_spawned;
    if (e.kind == EventKind::goal_reached && !m.goal_reached) {
      m.goal_reached = true;
      m.time_to_goal_s = e.t_s;
    }
  }
  m.rings_passed = static_cast<int>(rings.size());
  if (rings.size() >= 2)
    m.time_between_rings_s = (rings.back() - rings.front()) / static_cast<double>(rings.size() - 1);
  const ScenarioRules& rules = scenario.rules();
  if (rules.metric_applies("positional_error_m"))
    m.positional_error_m = positional_error(scenario, log);
  if (!rules.metric_applies("time_between_rings_s")) m.time_between_rings_s.reset();

  if (minutes > 0) {
    double stationary = 0, inaction = 0;
    executed_time(log, hold_s, duration_s, stationary, inaction);
    m.stationary_s_per_min = stationary / minutes;
    m.inaction_s_per_min = inaction / minutes;
    m.input_rate_per_min = m.votes / minutes;
    if (m.voters > 0) m.input_rate_per_member_per_min = m.input_rate_per_min / m.voters;
    m.rings_per_min = m.rings_passed / minutes;
    // Distinct voters in each 2 s window [2k, 2k + 2) (the paper's d).
    const auto windows = static_cast<std::size_t>(std::ceil(duration_s / 2.0));
    std::set<std::pair<std::size_t, agg::MemberId>> seen;
    for (const VoteRecord& v : log.votes)
      if (v.t_s < duration_s) seen.insert({static_cast<std::size_t>(v.t_s / 2.0), v.member});
    if (windows > 0) m.unique_voters_per_window = static_cast<double>(seen.size()) / windows;
  }

  // Reaction: from a wall's appearance until the heading has turned by 20 degrees.
  std::vector<double> reactions;
  for (const Event& e : log.events) {
    if (e.kind != EventKind::wall_spawned) continue;
    auto it = std::lower_bound(log.samples.begin(), log.samples.end(), e.t_s,
                               [](const Sample& s, double t) { return s.t_s < t; });
    if (it == log.samples.end()) continue;
    const double heading = it->yaw_rad;
    for (; it != log.samples.end(); ++it) {
      if (std::abs(wrap_angle(it->yaw_rad - heading)) >= reaction_heading_rad) {
        reactions.push_back(it->t_s - e.t_s);
        break;
      }
    }
  }
  m.walls_reacted = static_cast<int>(reactions.size());
  if (!reactions.empty()) {
    double sum = 0;
    for (double r : reactions) sum += r;
    m.reaction_time_s = sum / static_cast<double>(reactions.size());
  }
  if (!rules.metric_applies("reaction_time_s")) m.reaction_time_s.reset();
  return m;
}

std::string to_json(const Metrics& m, int indent) {
  auto opt = [](const std::optional<double>& v) -> nlohmann::json {
    return v ? nlohmann::json(*v) : nlohmann::json(nullptr);
  };
  nlohmann::ordered_json j = {
      {"duration_s", m.duration_s},
      {"votes", m.votes},
      {"voters", m.voters},
      {"decisions", m.decisions},
      {"time_between_rings_s", opt(m.time_between_rings_s)},
      {"positional_error_m", opt(m.positional_error_m)},
      {"stationary_s_per_min", m.stationary_s_per_min},
      {"inaction_s_per_min", m.inaction_s_per_min},
      {"input_rate_per_min", m.input_rate_per_min},
      {"input_rate_per_member_per_min", opt(m.input_rate_per_member_per_min)},
      {"unique_voters_per_window", m.unique_voters_per_window},
      {"reaction_time_s", opt(m.reaction_time_s)},
      {"walls_spawned", m.walls_spawned},
      {"walls_reacted", m.walls_reacted},
      {"rings_passed", m.rings_passed},
      {"rings_per_min", m.rings_per_min},
      {"collisions", m.collisions},
      {"goal_reached", m.goal_reached},
      {"time_to_goal_s", opt(m.time_to_goal_s)},
  };
  return j.dump(indent);
}

}  // namespace crowddrone::sim
