// What a calibration says: the fitted model as a crowd file (every fitted
// parameter with its source and interval, the laws compared) and as text for
// the terminal. The fitting itself is calibration.cpp.
#include <iomanip>
#include <nlohmann/json.hpp>
#include <sstream>

#include "server/lab/calibration.hpp"

namespace crowddrone::server {

nlohmann::json to_json(const Calibration& c, const std::string& what) {
  nlohmann::json j = sim::to_json(c.model);
  for (const FittedParameter& f : c.fitted) {
    auto& p = j["parameters"][f.name];
    p["source"] = "fitted: " + what + ": " + f.method + " (n = " + std::to_string(f.n) + ")";
    p["ci95"] = {f.lo, f.hi};
  }
  j["parameters"]["interval_law"]["source"] =
      "fitted: " + what + ": the best of exponential, gamma and lognormal by AIC";
  nlohmann::json laws = nlohmann::json::array();
  for (const fit::DistributionFit& l : c.interval_laws)
    laws.push_back({{"law", fit::to_string(l.law)},
                    {"aic", l.aic},
                    {"log_likelihood", l.log_likelihood},
                    {"ks_p", l.ks_p},
                    {"mean", l.mean},
                    {"n", l.n}});
  j["calibration"] = {
      {"runs", c.runs},        {"members", c.members},       {"votes", c.votes},
      {"interval_laws", laws}, {"not_fitted", c.not_fitted}, {"wall_latency_s", c.wall_latency_s}};
  if (c.lag_s) j["calibration"]["lag_s"] = {c.lag_s->value, c.lag_s->lo, c.lag_s->hi};
  if (c.tolerance)
    j["calibration"]["tolerance"] = {{"threshold", c.tolerance->threshold.value},
                                     {"slope", c.tolerance->slope.value},
                                     {"mcfadden_r2", c.tolerance->mcfadden_r2},
                                     {"n", c.tolerance->n},
                                     {"converged", c.tolerance->converged}};
  if (c.judgement) {
    auto estimate = [](const fit::Estimate& e) {
      return nlohmann::json{{"value", e.value}, {"ci95", {e.lo, e.hi}}};
    };
    const fit::Judgement& f = *c.judgement;
    j["calibration"]["judgement"] = {{"log_likelihood", f.log_likelihood},
                                     {"votes", f.votes},
                                     {"members", f.members},
                                     {"after_a_turn", f.held},
                                     {"release_ratio", estimate(f.release_ratio)},
                                     {"mistake_rate", estimate(f.mistake_rate)}};
  }
  if (c.side_habit)
    j["calibration"]["wall_side"] = {{"log_likelihood", c.side_habit->log_likelihood},
                                     {"members", c.side_habit->members},
                                     {"member_walls", c.side_habit->walls},
                                     {"decisions", c.side_habit->decisions}};
  return j;
}

std::string describe(const Calibration& c) {
  std::ostringstream out;
  out.precision(4);
  out << "calibrate: " << c.runs << " runs, " << c.members << " members, " << c.votes
      << " votes\n\n";
  for (const FittedParameter& f : c.fitted)
    out << "  " << f.name << " = " << f.value << "  [" << f.lo << ", " << f.hi << "]  n = " << f.n
        << "  (" << f.method << ")\n";
  out << "  interval_law = " << sim::to_string(c.model.interval_law) << "\n\n";
  out << "gaps within spells, less the shift, by AIC (best first):\n";
  for (const fit::DistributionFit& l : c.interval_laws)
    out << "  " << fit::to_string(l.law) << "  AIC " << l.aic << "  (delta "
        << l.aic - c.interval_laws.front().aic << ")  mean " << l.mean << "  KS p " << l.ks_p
        << "\n";
  if (c.lag_s)
    out << "\nfirst reading: the turn votes best explained by the error seen " << c.lag_s->value
        << " s [" << c.lag_s->lo << ", " << c.lag_s->hi << "] before them";
  if (c.tolerance)
    out << "\nturn votes on the heading error: threshold " << c.tolerance->threshold.value
        << " rad, slope " << c.tolerance->slope.value << ", McFadden R2 "
        << c.tolerance->mcfadden_r2 << ", n = " << c.tolerance->n << "\n";
  if (c.judgement) {
    const fit::Judgement& j = *c.judgement;
    auto line = [&](const char* name, const fit::Estimate& e) {
      out << "  " << name << " " << e.value << " [" << e.lo << ", " << e.hi << "]\n";
    };
    out << "the judgement's likelihood (" << j.votes << " votes, " << j.held
        << " after a turn vote, ln L " << j.log_likelihood << "):\n";
    line("reaction median (s)", j.reaction_median_s);
    line("reaction log-sd, members' and votes'", j.reaction_sigma);
    line("tolerance (rad)", j.tolerance_rad);
    line("tolerance log-sd, members' and votes'", j.tolerance_spread);
    line("release ratio", j.release_ratio);
    line("release log-sd", j.release_spread);
    line("mistake rate", j.mistake_rate);
  }
  if (c.side_habit)
    out << "after walls: " << c.side_habit->decisions << " informative decisions at "
        << c.side_habit->walls << " member-walls of " << c.side_habit->members << " members, ln L "
        << c.side_habit->log_likelihood << "\n";
  if (!c.wall_latency_s.empty()) {
    double sum = 0;
    for (double l : c.wall_latency_s) sum += l;
    out << "first turn vote after a wall: mean " << sum / double(c.wall_latency_s.size())
        << " s over " << c.wall_latency_s.size() << " members' reactions\n";
  }
  out << "\nnot fitted (defaults kept):\n";
  for (const std::string& s : c.not_fitted) out << "  " << s << "\n";
  return out.str();
}

}  // namespace crowddrone::server
