#include "server/lab/calibration.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <sstream>
#include <stdexcept>
#include <tuple>

#include "server/lab/habits.hpp"
#include "server/lab/replay.hpp"
#include "server/lab/statistics.hpp"
#include "sim/bots.hpp"
#include "sim/geometry.hpp"

namespace crowddrone::server {

namespace {

constexpr double z95 = 1.959964;
constexpr double error_step_s = 0.01;   // what the crowd saw, sampled every 10 ms
constexpr double max_latency_s = 5.0;   // a reaction to a wall later than this is not one
constexpr double max_lag_s = 3.0;       // reactions searched for: reaction_median_s's range
constexpr double wall_window_s = 20.0;  // decisions after a wall that may be a side habit's

// A spread across members: sqrt(var(log v_i) - mean((se_i / v_i)^2)), 0 when
// the members differ no more than their own sampling error says.
std::optional<double> spread(const std::vector<std::pair<double, double>>& value_se) {
  if (value_se.size() < 3) return std::nullopt;
  std::vector<double> logs;
  double noise = 0;
  for (const auto& [v, se] : value_se) {
    logs.push_back(std::log(v));
    noise += (se / v) * (se / v) / static_cast<double>(value_se.size());
  }
  const stats::Summary m = stats::summarize(logs);
  return std::sqrt(std::max(0.0, m.sd * m.sd - noise));
}

struct Member {
  std::size_t run;
  agg::MemberId id;
  std::vector<double> votes;  // times
  std::vector<agg::Action> actions;
  std::vector<double> departures;  // member_left times
};

bool is_turn(agg::Action a) { return a == agg::Action::left || a == agg::Action::right; }

// The last vote member m pressed before it looked, at `look_s`, for its i-th
// vote (what a hold holds: bots.hpp).
std::optional<agg::Action> last_before(const Member& m, std::size_t i, double look_s) {
  while (i > 0 && m.votes[i - 1] >= look_s) --i;
  if (i == 0) return std::nullopt;
  return m.actions[i - 1];
}

// What the crowd saw at one moment: the signed heading error to the pursuit
// target, and to each side's target of a wall ahead (NaN: no wall ahead).
struct Seen {
  double opening, left, right;
};

// What was seen at time t, of samples `dt` apart.
const Seen& seen_when(const std::vector<Seen>& e, double dt, double t) {
  const auto k =
      static_cast<std::size_t>(std::clamp(std::floor(t / dt), 0.0, double(e.size() - 1)));
  return e[k];
}

// Each member's informative decisions after each wall of its run appeared
// (habits.hpp): a vote decided `lag` before it was cast, within
// wall_window_s of the wall and before the next, while a wall is ahead,
// where a side more than a right angle off the opening's way calls for
// another vote than the opening, and the member cast one of the three.
std::vector<std::vector<fit::WallDecisions>> wall_decisions(
    const std::vector<Member>& members, const std::vector<CalibrationRun>& runs,
    const std::vector<std::vector<Seen>>& seen, const std::vector<double>& dt, double lag,
    double tolerance, double release) {
  std::vector<std::vector<fit::WallDecisions>> out;
  for (const Member& m : members) {
    if (seen[m.run].empty()) continue;
    std::vector<double> walls;
    for (const sim::Event& e : runs[m.run].run.log.events)
      if (e.kind == sim::EventKind::wall_spawned) walls.push_back(e.t_s);
    std::vector<fit::WallDecisions>& own = out.emplace_back();
    for (std::size_t w = 0; w < walls.size(); ++w) {
      const double end = w + 1 < walls.size() ? std::min(walls[w + 1], walls[w] + wall_window_s)
                                              : walls[w] + wall_window_s;
      fit::WallDecisions d;
      for (std::size_t i = 0; i < m.votes.size(); ++i) {
        const double t = m.votes[i] - lag;
        if (t < walls[w] || t >= end) continue;
        const Seen& s = seen_when(seen[m.run], dt[m.run], t);
        if (std::isnan(s.left)) continue;  // no wall ahead
        const auto last = last_before(m, i, t);
        // The model's judgement (bots.hpp) with the pooled values, heading
        // for the opening, or keeping to either side.
        auto judged = [&](std::optional<double> side) {
          return sim::human_judgement(s.opening, side, last, tolerance, release);
        };
        const agg::Action vote = m.actions[i], opening = judged(std::nullopt),
                          left = judged(s.left), right = judged(s.right);
        // (A vote that none of the three calls for is a random action under
        // every side and regime alike, so leaving it out biases only the
        // fitted flip. One the other side calls for counts as a flip under
        // this side's both regimes, which biases the flip alone too.)
        if ((left == opening && right == opening) ||
            (vote != opening && vote != left && vote != right))
          continue;
        d.as_left.push_back({t - walls[w], vote == left, vote == opening});
        d.as_right.push_back({t - walls[w], vote == right, vote == opening});
      }
      if (!d.as_left.empty()) own.push_back(std::move(d));
    }
  }
  return out;
}

// One calibration under way: the runs in one order, what each stage found
// that a later one reads, and the result. calibrate() runs the stages in turn.
struct Calibrating {
  Calibrating(std::vector<CalibrationRun> sorted, const CalibrateOptions& options)
      : runs(std::move(sorted)), tau(options.pause_threshold_s) {}
  Calibrating(const Calibrating&) = delete;
  Calibrating& operator=(const Calibrating&) = delete;

  // A parameter fitted: clamped to its range, set in the model, recorded.
  void fitted(const std::string& name, double v, double lo, double hi, long n,
              const std::string& method) {
    const sim::HumanParameter* p = sim::find_human_parameter(name);
    const double clamped = std::clamp(v, p->lo, p->hi);
    p->set(model, clamped);
    c.fitted.push_back({name, clamped, lo, hi, n, method});
  }

  void gather_members();
  void fit_pace();
  void fit_pauses();
  void fit_departures();
  void fit_late_joins();
  void replay_what_was_seen();
  void fit_reaction_lag();
  std::vector<double> fit_view_delay();
  void fit_judgement(const std::vector<double>& member_delay);
  void fit_threshold();
  void fit_wall_habit();
  void record_wall_latency();
  void note_unidentified();
  void seen(double at_lag, std::size_t every, std::vector<double>& xs,
            std::vector<std::uint8_t>& ys, std::vector<std::uint8_t>* walls = nullptr) const;

  const std::vector<CalibrationRun> runs;
  const double tau;  // the pause threshold
  Calibration c;
  sim::HumanModel& model = c.model;
  std::vector<Member> members;
  // The gaps within spells, the pauses' excess over the threshold, and the
  // time from first to last vote with the gaps it held.
  stats::Summary gm;
  std::vector<double> excess;
  double span = 0;
  long counted = 0;
  // What the crowd saw in each run, and its sample spacing.
  std::vector<std::vector<Seen>> error;
  std::vector<double> error_dt;
  // Each vote of a run that was seen: a turn or not, and its member.
  std::vector<std::uint8_t> y;
  std::vector<std::size_t> owner;
  // The reaction's lag and its interval, and what each vote saw at the lag.
  double lag = 0, lag_lo = 0, lag_hi = 0;
  std::vector<double> x;
  std::vector<std::uint8_t> walled;
};

// Every member's votes and departures.
void Calibrating::gather_members() {
  for (std::size_t r = 0; r < runs.size(); ++r) {
    std::map<agg::MemberId, std::size_t> index;
    for (const sim::VoteRecord& v : runs[r].run.log.votes) {
      auto [it, added] = index.try_emplace(v.member, members.size());
      if (added) members.push_back({r, v.member, {}, {}, {}});
      members[it->second].votes.push_back(v.t_s);
      members[it->second].actions.push_back(v.action);
      ++c.votes;
    }
    for (const sim::Event& e : runs[r].run.log.events)
      if (e.kind == sim::EventKind::member_left) {
        const auto it = index.find(static_cast<agg::MemberId>(e.index));
        if (it != index.end()) members[it->second].departures.push_back(e.t_s);
      }
  }
  c.runs = static_cast<int>(runs.size());
  c.members = static_cast<int>(members.size());
}

// Gaps within spells (and the pauses' excess), then the shifted law of the
// gaps. Members differ in pace, so the typical member's mean is the geometric
// mean of members' own means (a pace factor has median 1), and each gap is
// rescaled to it before the law is fitted.
void Calibrating::fit_pace() {
  std::vector<double> gaps;
  std::vector<double> owner_mean;  // by gap: its member's own mean gap (0: too few to tell)
  std::vector<std::pair<double, double>> member_means;  // (mean gap, its standard error)
  for (const Member& m : members) {
    std::vector<double> own;
    for (std::size_t i = 1; i < m.votes.size(); ++i) {
      const double g = m.votes[i] - m.votes[i - 1];
      const bool departed = std::any_of(m.departures.begin(), m.departures.end(), [&](double d) {
        return d > m.votes[i - 1] && d <= m.votes[i];
      });
      if (!departed && g <= tau)
        own.push_back(g);
      else if (g > tau)
        excess.push_back(g - tau);
    }
    if (m.votes.size() >= 2) {
      span += m.votes.back() - m.votes.front();
      counted += static_cast<long>(m.votes.size()) - 1;
    }
    if (own.size() >= 10) {
      const stats::Summary mm = stats::summarize(own);
      member_means.emplace_back(mm.mean, mm.sd / std::sqrt(static_cast<double>(mm.n)));
      owner_mean.insert(owner_mean.end(), own.size(), mm.mean);
    } else {
      owner_mean.insert(owner_mean.end(), own.size(), 0.0);  // too few: not rescaled
    }
    gaps.insert(gaps.end(), own.begin(), own.end());
  }
  if (gaps.size() < 3)
    throw std::invalid_argument("calibrate: too few votes: " + std::to_string(gaps.size()) +
                                " gaps within spells of voting (at least 3 needed)");

  const double shift = *std::min_element(gaps.begin(), gaps.end());
  gm = stats::summarize(gaps);
  double typical = gm.mean, typical_lo = gm.mean - z95 * gm.sd / std::sqrt(double(gm.n)),
         typical_hi = gm.mean + z95 * gm.sd / std::sqrt(double(gm.n));
  std::string typical_method = "the mean gap within spells (gaps up to the pause threshold)";
  if (member_means.size() >= 3) {
    std::vector<double> logs;
    logs.reserve(member_means.size());
    for (const auto& mm : member_means) logs.push_back(std::log(mm.first));
    const stats::Summary lm = stats::summarize(logs);
    const double half = z95 * lm.sd / std::sqrt(double(lm.n));
    typical = std::exp(lm.mean);
    typical_lo = std::exp(lm.mean - half);
    typical_hi = std::exp(lm.mean + half);
    typical_method = "the geometric mean of members' own mean gaps within spells";
  }
  std::vector<double> rest;
  for (std::size_t i = 0; i < gaps.size(); ++i) {
    const double scale = owner_mean[i] > shift ? (typical - shift) / (owner_mean[i] - shift) : 1.0;
    if (gaps[i] - shift > 1e-6) rest.push_back((gaps[i] - shift) * scale);
  }
  if (rest.size() < 3)
    throw std::invalid_argument("calibrate: too few votes: " + std::to_string(rest.size()) +
                                " gaps longer than the shortest (at least 3 needed)");
  // The shift's interval: the minimum of n draws above it, exponential in the
  // rest's mean / n (a bound, for the exponential; other laws start slower).
  const double rest_mean = stats::summarize(rest).mean, n_gaps = static_cast<double>(gaps.size());
  fitted("interval_min_s", shift, std::max(0.0, shift - std::log(20.0) * rest_mean / n_gaps), shift,
         static_cast<long>(gaps.size()),
         "the shortest gap within a spell (the interval as for an exponential rest)");
  fitted("interval_mean_s", typical, typical_lo, typical_hi, gm.n, typical_method);
  c.interval_laws = fit::fit_all(rest);
  const fit::DistributionFit& law = c.interval_laws.front();
  model.interval_law = law.law;
  if (law.law == fit::Law::gamma)
    fitted("interval_shape", law.p1.value, law.p1.lo, law.p1.hi, law.n,
           "the gamma law's shape k (gamma best by AIC)");
  else if (law.law == fit::Law::lognormal)
    fitted("interval_shape", law.p2.value, law.p2.lo, law.p2.hi, law.n,
           "the lognormal law's sigma (lognormal best by AIC)");
  else
    c.not_fitted.push_back("interval_shape: the exponential (best by AIC) has no shape");
  if (const auto s = spread(member_means))
    fitted("pace_spread", *s, *s, *s, static_cast<long>(member_means.size()),
           "the spread of members' mean gaps less their sampling error");
  else
    c.not_fitted.push_back("pace_spread: fewer than 3 members with 10 gaps");
}

// Pauses and spells.
void Calibrating::fit_pauses() {
  if (excess.size() >= 3) {
    const fit::DistributionFit p = fit::fit(fit::Law::exponential, excess);
    fitted("pause_mean_s", p.p1.value, p.p1.lo, p.p1.hi, p.n,
           "the pauses' excess over the threshold (an exponential has no memory)");
    const double share = std::min(0.99, gm.mean * static_cast<double>(counted) / span);
    const double ratio = share / (1 - share);
    fitted("active_mean_s", p.p1.value * ratio, p.p1.lo * ratio, p.p1.hi * ratio, counted,
           "the share of time voting (votes x mean gap / time from first to last vote)");
  } else {
    c.not_fitted.push_back("pause_mean_s, active_mean_s: fewer than 3 pauses");
  }
}

// Departures: the absence after each, less one mean gap, is a pause longer than leave_after.
void Calibrating::fit_departures() {
  std::vector<double> absences;
  for (const Member& m : members)
    for (double d : m.departures) {
      const auto next = std::upper_bound(m.votes.begin(), m.votes.end(), d);
      if (next != m.votes.end()) absences.push_back(*next - d - gm.mean);
    }
  if (absences.size() >= 3) {
    const stats::Summary a = stats::summarize(absences);
    const double half = z95 * a.sd / std::sqrt(double(a.n));
    const double leave = a.mean - model.pause_mean_s;
    fitted("leave_after_s", leave, leave - half, leave + half, a.n,
           "the mean absence after a departure (less one gap) less the mean pause");
  } else {
    c.not_fitted.push_back("leave_after_s: fewer than 3 departures followed by a return");
  }
}

// Late joiners: a first vote after the threshold.
void Calibrating::fit_late_joins() {
  long late = 0;
  double latest = 0;
  for (const Member& m : members)
    if (m.votes.front() > tau) {
      ++late;
      latest = std::max(latest, m.votes.front() - gm.mean);
    }
  const fit::Estimate share = fit::proportion(late, std::max<long>(1, c.members));
  fitted("late_join_fraction", share.value, share.lo, share.hi, c.members,
         "members whose first vote came after the pause threshold");
  if (late >= 2 && latest > tau) {
    // Joins seen as late are U(tau, max): the unbiased maximum, and its
    // interval [latest, tau + (latest - tau) 0.05^(-1/n)].
    const double n = static_cast<double>(late), seen_late = latest - tau;
    fitted("late_join_max_s", tau + seen_late * (n + 1) / n, latest,
           tau + seen_late * std::pow(0.05, -1.0 / n), late,
           "the latest join (first vote less one gap) as the maximum of U(threshold, max)");
  } else {
    c.not_fitted.push_back("late_join_max_s: fewer than 2 late joiners");
  }
}

// What the crowd saw: replay each run, the heading error to the pursuit
// target every 10 ms; then each vote of those runs, a turn or not.
void Calibrating::replay_what_was_seen() {
  error.assign(runs.size(), {});
  error_dt.assign(runs.size(), error_step_s);  // each run's sample spacing
  for (std::size_t r = 0; r < runs.size(); ++r) {
    long step = 0;
    replay(runs[r].run, *runs[r].scenario, runs[r].run.aggregator, [&](const sim::Arena& a) {
      const long stride = std::max<long>(1, std::lround(error_step_s / a.config().dt_s));
      error_dt[r] = static_cast<double>(stride) * a.config().dt_s;
      if (step++ % stride != 0) return;
      const sim::Observation o{a.scenario(), a.progress(), a.drone()};
      const sim::Vec2 p = a.drone().position_m.xy();
      auto heading_error = [&](std::optional<sim::Vec2> target) {
        return target ? sim::wrap_angle(std::atan2(target->y - p.y, target->x - p.x) -
                                        a.drone().yaw_rad())
                      : std::nan("");
      };
      const sim::ScenarioRules& rules = a.scenario().rules();
      error[r].push_back(
          {heading_error(sim::pursuit_target(o)),
           heading_error(rules.side_target(a.scenario(), a.progress(), p, true, 1.5)),
           heading_error(rules.side_target(a.scenario(), a.progress(), p, false, 1.5))});
    });
  }
  for (std::size_t mi = 0; mi < members.size(); ++mi)
    if (!error[members[mi].run].empty())
      for (agg::Action a : members[mi].actions) {
        y.push_back(is_turn(a) ? 1 : 0);
        owner.push_back(mi);
      }
}

// The size of the heading error each vote saw `at_lag` seconds before it;
// with `every` > 1, of every `every`-th vote only (and y to match, in `ys`).
// (`walls`, if given: whether a wall was ahead, where a member may keep to its side.)
void Calibrating::seen(double at_lag, std::size_t every, std::vector<double>& xs,
                       std::vector<std::uint8_t>& ys, std::vector<std::uint8_t>* walls) const {
  xs.clear();
  ys.clear();
  if (walls) walls->clear();
  std::size_t v = 0;
  for (const Member& m : members) {
    const std::vector<Seen>& e = error[m.run];
    if (e.empty()) continue;
    for (double t : m.votes) {
      if (v % every == 0) {
        const Seen& s = seen_when(e, error_dt[m.run], t - at_lag);
        xs.push_back(std::abs(s.opening));
        ys.push_back(y[v]);
        if (walls) walls->push_back(std::isnan(s.left) ? 0 : 1);
      }
      ++v;
    }
  }
}

// The reaction: the lag at which the votes are best explained by what was
// seen: the profile likelihood of the logistic fit over lags, every 0.25 s
// from 0 to 3 s then every 0.05 s around the best (on at most 4,000 votes);
// its interval, the lags within 1.92 of the best log-likelihood. Then the
// regression at that lag.
void Calibrating::fit_reaction_lag() {
  std::vector<double> xs;
  std::vector<std::uint8_t> ys;
  const std::size_t every = std::max<std::size_t>(1, y.size() / 4000);
  std::map<double, double> profile;  // lag -> log-likelihood
  auto at = [&](double l) {
    l = std::round(l * 100) / 100;
    if (l < 0 || l > max_lag_s || profile.count(l)) return;
    seen(l, every, xs, ys);
    profile[l] = fit::logistic(xs, ys).log_likelihood;
  };
  auto best_lag = [&] {
    return std::max_element(profile.begin(), profile.end(),
                            [](const auto& a, const auto& b) { return a.second < b.second; })
        ->first;
  };
  for (double l = 0; l <= max_lag_s + 1e-9; l += 0.25) at(l);
  const double coarse = best_lag();
  for (double l = coarse - 0.25; l <= coarse + 0.25 + 1e-9; l += 0.05) at(l);
  const auto best = profile.find(best_lag());
  lag = lag_lo = lag_hi = best->first;
  for (const auto& [l, ll] : profile)
    if (ll >= best->second - 1.92 * (every > 1 ? 1.0 / static_cast<double>(every) : 1.0)) {
      lag_lo = std::min(lag_lo, l);
      lag_hi = std::max(lag_hi, l);
    }
  c.lag_s = fit::Estimate{lag, lag_lo, lag_hi};
  std::vector<std::uint8_t> turned;
  seen(lag, 1, x, turned, &walled);
  c.tolerance = fit::logistic(x, y);
}

// The view's delay: each member's video lag as its page reported it
// (video_lag); the judgement's reaction is then what is left of the lag.
// Returns each member's delay (the default where its page reported none).
std::vector<double> Calibrating::fit_view_delay() {
  std::vector<double> member_delay(members.size(), model.view_delay_s);
  std::vector<double> logs;
  for (std::size_t mi = 0; mi < members.size(); ++mi) {
    const auto& lags = runs[members[mi].run].run.view_delay_s;
    if (const auto it = lags.find(members[mi].id); it != lags.end() && it->second > 0) {
      member_delay[mi] = it->second;
      logs.push_back(std::log(it->second));
    }
  }
  if (logs.empty()) {
    c.not_fitted.push_back(
        "view_delay_s, view_delay_spread: the log has no video lag from the workers' pages "
        "(video_lag): the default kept, and the reaction fitted net of it");
    return member_delay;
  }
  const stats::Summary ls = stats::summarize(logs);
  const double median = std::exp(ls.mean);
  const auto n = static_cast<long>(logs.size());
  const std::string how = "the members' video lag (the median of each one's video_lag p50)";
  fitted("view_delay_s", median, std::exp(ls.mean - ls.ci95_half), std::exp(ls.mean + ls.ci95_half),
         n, how + ": their geometric mean");
  if (logs.size() >= 3) {
    const auto [spread_lo, spread_hi] = stats::sd_ci95(ls.sd, logs.size());
    fitted("view_delay_spread", ls.sd, spread_lo, spread_hi, n,
           how + ": the sd of their logs (chi-squared interval)");
  } else
    c.not_fitted.push_back("view_delay_spread: fewer than three members with a video lag");
  for (std::size_t mi = 0; mi < members.size(); ++mi)
    if (!runs[members[mi].run].run.view_delay_s.contains(members[mi].id))
      member_delay[mi] = model.view_delay_s;
  return member_delay;
}

// The judgement's likelihood (judgement.hpp), from the lag and the
// regression's threshold: votes with no wall ahead in the five seconds
// before them (the longest reaction; with a wall ahead a member may keep to
// its side instead). Where it cannot be fitted, c.judgement stays empty.
void Calibrating::fit_judgement(const std::vector<double>& member_delay) {
  std::vector<std::vector<double>> opening(runs.size());
  for (std::size_t r = 0; r < runs.size(); ++r)
    for (const Seen& s : error[r]) opening[r].push_back(s.opening);
  std::vector<fit::JudgedVote> judged;
  for (std::size_t mi = 0; mi < members.size(); ++mi) {
    const Member& m = members[mi];
    if (error[m.run].empty()) continue;
    for (std::size_t i = 0; i < m.votes.size(); ++i) {
      bool walled_then = false;
      for (double back = 0; back <= max_latency_s && !walled_then; back += 0.25)
        walled_then = !std::isnan(seen_when(error[m.run], error_dt[m.run], m.votes[i] - back).left);
      if (!walled_then)
        judged.push_back(
            {opening[m.run], error_dt[m.run], m.votes, m.actions, i, mi, member_delay[mi]});
    }
  }
  try {
    c.judgement =
        fit::fit_judgement(judged, members.size(), std::max(0.05, lag - model.view_delay_s),
                           c.tolerance->threshold.value);
  } catch (const std::invalid_argument& e) {
    c.not_fitted.push_back(std::string("turn_release_ratio, release_spread, reaction_sigma: ") +
                           e.what());
    return;
  }
  const fit::Judgement& j = *c.judgement;
  const std::string how =
      "maximum likelihood of the votes with no wall ahead over the reaction's and the "
      "tolerance's spread, with random votes and a turn held to a ratio of the tolerance "
      "(sandwich intervals, members as clusters; " +
      std::to_string(j.votes) + " votes, " + std::to_string(j.held) + " after a turn vote)";
  auto from = [&](const char* name, const fit::Estimate& e) {
    fitted(name, e.value, e.lo, e.hi, j.votes, how);
  };
  from("reaction_median_s", j.reaction_median_s);
  fitted("reaction_sigma", j.reaction_sigma.value, j.reaction_sigma.lo, j.reaction_sigma.hi,
         j.votes, how + "; members' spread and each vote's together: reaction_spread kept");
  from("turn_tolerance_rad", j.tolerance_rad);
  fitted("tolerance_spread", j.tolerance_spread.value, j.tolerance_spread.lo, j.tolerance_spread.hi,
         j.votes, how + "; members' spread and each vote's together");
  fitted("turn_release_ratio", std::min(1.0, j.release_ratio.value),
         std::min(1.0, j.release_ratio.lo), std::min(1.0, j.release_ratio.hi), j.votes, how);
  from("release_spread", j.release_spread);
  from("mistake_rate", j.mistake_rate);
}

// Without the judgement: the reaction is the lag less the view's delay, the
// tolerance the regression's threshold, mistakes and the members' thresholds
// from the votes as the regression saw them.
void Calibrating::fit_threshold() {
  fitted("reaction_median_s", lag - model.view_delay_s, lag_lo - model.view_delay_s,
         lag_hi - model.view_delay_s, static_cast<long>(y.size()),
         "the lag (0..3 s, to 0.05 s) at which the heading error best explains the turn "
         "votes (profile likelihood), less the view's delay");
  const fit::Estimate& t = c.tolerance->threshold;
  fitted("turn_tolerance_rad", t.value, t.lo, t.hi, c.tolerance->n,
         "logistic regression of turn votes on the heading error one reaction before the vote "
         "(P(turn) = 1/2)");
  // Mistakes: well within the tolerance (under a quarter of it, where a
  // member who sees a little late still sees no need) a member votes forward, so a turn
  // there is a random action (which is a turn half the time); but not
  // with a wall ahead, where it may be keeping to its side.
  long inside = 0, turns = 0;
  for (std::size_t i = 0; i < x.size(); ++i)
    if (x[i] < model.turn_tolerance_rad / 4 && walled[i] == 0) {
      ++inside;
      turns += y[i];
    }
  if (inside >= 10) {
    const fit::Estimate share = fit::proportion(turns, inside);
    fitted("mistake_rate", std::min(1.0, 2 * share.value), 2 * share.lo,
           std::min(1.0, 2 * share.hi), inside,
           "twice the share of turn votes at a heading error under a quarter of the tolerance (a "
           "random action is a turn half the time)");
  } else {
    c.not_fitted.push_back("mistake_rate: fewer than 10 votes well within the tolerance");
  }
  // Members' own thresholds.
  std::vector<std::pair<double, double>> own;
  std::size_t unfit = 0;  // members with 40 votes whose votes give no threshold
  for (std::size_t mi = 0; mi < members.size(); ++mi) {
    std::vector<double> mx;
    std::vector<std::uint8_t> my;
    for (std::size_t i = 0; i < x.size(); ++i)
      if (owner[i] == mi) {
        mx.push_back(x[i]);
        my.push_back(y[i]);
      }
    if (mx.size() < 40) continue;
    try {
      const fit::Logistic l = fit::logistic(mx, my);
      if (l.converged && l.threshold.value > 0 && std::isfinite(l.threshold.hi))
        own.emplace_back(l.threshold.value, (l.threshold.hi - l.threshold.lo) / (2 * z95));
      else
        ++unfit;  // no threshold, or none with a bounded interval
    } catch (const std::invalid_argument&) {
      ++unfit;  // every vote a turn, or none, or one heading: no threshold
    }
  }
  const std::string unfit_note =
      unfit > 0 ? " (" + std::to_string(unfit) + " members whose votes give no threshold left out)"
                : "";
  if (const auto s = spread(own))
    fitted("tolerance_spread", *s, *s, *s, static_cast<long>(own.size()),
           "the spread of members' own thresholds less their sampling error" + unfit_note);
  else
    c.not_fitted.push_back("tolerance_spread: fewer than 3 members with 40 votes to fit" +
                           unfit_note);
}

// Going around walls (habits.hpp), judged with the fitted reaction (and the
// view's delay: what was seen is that much older), tolerance and hold.
void Calibrating::fit_wall_habit() {
  try {
    const fit::SideHabit side = fit::fit_side_habit(
        wall_decisions(members, runs, error, error_dt, model.reaction_median_s + model.view_delay_s,
                       model.turn_tolerance_rad, model.turn_release_ratio));
    const std::string how =
        "maximum likelihood over members' decisions after walls appeared where a side off the "
        "opening's way calls for another vote (" +
        std::to_string(side.walls) + " member-walls of " + std::to_string(side.members) +
        " members)";
    fitted("wall_side_habit", side.habit.value, side.habit.lo, side.habit.hi, side.decisions, how);
    if (side.habit.value > 0) {
      fitted("left_share", side.left_share.value, side.left_share.lo, side.left_share.hi,
             side.members, how);
      fitted("wall_search_mean_s", side.search_mean_s.value, side.search_mean_s.lo,
             side.search_mean_s.hi, side.decisions, how);
    } else {
      c.not_fitted.push_back("left_share, wall_search_mean_s: no side habit found to tell them by");
    }
    c.side_habit = side;
  } catch (const std::invalid_argument& e) {
    c.not_fitted.push_back(std::string("wall_side_habit, left_share, wall_search_mean_s: ") +
                           e.what());
  }
}

// For the record, in runs with walls: the first turn vote after a wall
// appears (a reaction plus the wait for the member's next vote).
void Calibrating::record_wall_latency() {
  for (const Member& m : members)
    for (const sim::Event& e : runs[m.run].run.log.events) {
      if (e.kind != sim::EventKind::wall_spawned) continue;
      const auto after = std::upper_bound(m.votes.begin(), m.votes.end(), e.t_s);
      if (after == m.votes.begin() || *(after - 1) < e.t_s - tau) continue;  // not voting then
      for (auto it = after; it != m.votes.end() && *it - e.t_s <= max_latency_s; ++it)
        if (is_turn(m.actions[static_cast<std::size_t>(it - m.votes.begin())])) {
          c.wall_latency_s.push_back(*it - e.t_s);
          break;
        }
    }
}

void Calibrating::note_unidentified() {
  for (const char* name :
       {"reaction_spread", "sees_drone", "content_skip", "discontent_repeat", "repeat_after_s"})
    c.not_fitted.push_back(std::string(name) + ": not identified by these logs (the default)");
}

// One order for the same runs however the file numbered them (an
// evaluation's workers number them as they finish).
std::vector<CalibrationRun> in_order(const std::vector<CalibrationRun>& given) {
  std::vector<const CalibrationRun*> order;
  order.reserve(given.size());
  for (const CalibrationRun& r : given) order.push_back(&r);
  std::stable_sort(order.begin(), order.end(),
                   [](const CalibrationRun* a, const CalibrationRun* b) {
                     return std::tie(a->run.scenario, a->run.aggregator, a->run.seed, a->run.id) <
                            std::tie(b->run.scenario, b->run.aggregator, b->run.seed, b->run.id);
                   });
  std::vector<CalibrationRun> runs;
  runs.reserve(order.size());
  for (const CalibrationRun* r : order) runs.push_back(*r);
  return runs;
}

}  // namespace

Calibration calibrate(const std::vector<CalibrationRun>& given, const CalibrateOptions& options) {
  Calibrating f(in_order(given), options);
  f.gather_members();
  f.fit_pace();
  f.fit_pauses();
  f.fit_departures();
  f.fit_late_joins();
  f.replay_what_was_seen();
  try {
    f.fit_reaction_lag();
    f.fit_judgement(f.fit_view_delay());
    if (!f.c.judgement) f.fit_threshold();
    f.fit_wall_habit();
  } catch (const std::invalid_argument& e) {
    f.c.not_fitted.push_back(std::string("reaction_median_s, reaction_sigma, turn_tolerance_rad, "
                                         "tolerance_spread, mistake_rate, turn_release_ratio, "
                                         "release_spread: ") +
                             e.what());
  }
  f.record_wall_latency();
  f.note_unidentified();
  return std::move(f.c);
}

}  // namespace crowddrone::server
