#include "sim/bots.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <initializer_list>
#include <string_view>

namespace crowddrone::sim {

namespace {

constexpr double turn_threshold_rad = 0.8;

// splitmix64: independent seeds for each bot from one run seed.
std::uint64_t mix(std::uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

// The parts joined, as one error (one allocation, not a temporary per `+`).
std::invalid_argument parse_error(std::initializer_list<std::string_view> parts) {
  std::string what;
  for (std::string_view p : parts) what += p;
  return std::invalid_argument(what);
}

}  // namespace

std::string_view to_string(BotKind k) {
  switch (k) {
    case BotKind::optimal: return "optimal";
    case BotKind::random: return "random";
    case BotKind::malicious: return "malicious";
    case BotKind::idle: return "idle";
    case BotKind::human: return "human";
    case BotKind::flooder: return "flooder";
    case BotKind::sybil: return "sybil";
  }
  return "?";
}

CrowdSpec parse_crowd_spec(const std::string& spec) {
  const std::string valid =
      " (valid kinds: optimal, random, malicious, idle, human, human@MODEL.json, flooder, sybil; "
      "e.g. optimal:5,malicious:1)";
  CrowdSpec crowd;
  std::vector<BotKind>& out = crowd.kinds;
  bool model_read = false;
  if (spec.empty()) throw std::invalid_argument("empty crowd spec" + valid);
  std::size_t pos = 0;
  while (pos <= spec.size()) {
    const std::size_t comma = std::min(spec.find(',', pos), spec.size());
    const std::string item = spec.substr(pos, comma - pos);
    const std::size_t colon = item.rfind(':');
    std::string name = item.substr(0, colon);
    if (name.rfind("human@", 0) == 0) {
      // One model per crowd: a second file must be the same file.
      const std::string file = name.substr(6);
      if (file.empty()) throw parse_error({"'human@' needs a model file, e.g. human@model.json:8"});
      if (model_read && file != crowd.human_file)
        throw parse_error({"one human model per crowd: '", crowd.human_file, "' and '", file, "'"});
      if (!model_read) crowd.human = read_human_model(file);
      crowd.human_file = file;
      model_read = true;
      name = "human";
    } else if (name == "human" && model_read) {
      throw parse_error({"one human model per crowd: 'human' and 'human@", crowd.human_file, "'"});
    }
    BotKind kind;
    if (name == "optimal")
      kind = BotKind::optimal;
    else if (name == "random")
      kind = BotKind::random;
    else if (name == "malicious")
      kind = BotKind::malicious;
    else if (name == "idle")
      kind = BotKind::idle;
    else if (name == "human")
      kind = BotKind::human;
    else if (name == "flooder")
      kind = BotKind::flooder;
    else if (name == "sybil")
      kind = BotKind::sybil;
    else
      throw parse_error({"unknown crowd member kind '", name, "'", valid});
    int count = 1;
    if (colon != std::string::npos) {
      const std::string n = item.substr(colon + 1);
      auto [ptr, ec] = std::from_chars(n.data(), n.data() + n.size(), count);
      if (ec != std::errc{} || ptr != n.data() + n.size() || count < 0 || count > 100000)
        throw parse_error(
            {"bad count '", n, "' for '", name, "' (expected a whole number 0..100000)"});
    }
    out.insert(out.end(), static_cast<std::size_t>(count), kind);
    pos = comma + 1;
  }
  return crowd;
}

std::vector<BotKind> parse_crowd(const std::string& spec) { return parse_crowd_spec(spec).kinds; }

Vec2 pursuit_target(const Observation& o, double lookahead_m) {
  return o.scenario.rules().pursuit_target(o.scenario, o.progress, o.drone.position_m.xy(),
                                           lookahead_m);
}

Bot::Bot(BotKind kind, std::uint64_t seed, const HumanModel& human)
    : kind_(kind), rng_(seed), human_(human) {
  multiplier_ = std::uniform_real_distribution<>(1.0, 3.0)(rng_);
  next_vote_s_ = std::uniform_real_distribution<>(0.2, 2.0)(rng_);
  if (kind_ == BotKind::flooder) next_vote_s_ = 0.1;
  if (kind_ == BotKind::sybil) next_vote_s_ = std::uniform_real_distribution<>(0, 1.0 / 9)(rng_);
  if (kind_ == BotKind::human) {
    if (std::string why = validate(human_); !why.empty())
      throw std::invalid_argument("human model: " + why);
    // This member's own pace, reaction and tolerance.
    pace_ = lognormal_factor(human_.pace_spread);
    reaction_scale_ = lognormal_factor(human_.reaction_spread);
    tolerance_rad_ = human_.turn_tolerance_rad * lognormal_factor(human_.tolerance_spread);
    // (Habits draw only when they are on: a model without them flies as before.)
    release_ratio_ =
        std::min(1.0, human_.turn_release_ratio * lognormal_factor(human_.release_spread));
    if (human_.wall_side_habit > 0) left_ = uniform() < human_.left_share;
    const bool late = uniform() < human_.late_join_fraction;
    const double join =
        late ? std::uniform_real_distribution<>(0, human_.late_join_max_s)(rng_) : 0;
    if (join > 0) absent_.emplace_back(0.0, join);
    present_ = join <= 0;
    planned_phase_end_s_ = join;  // the first spell of voting starts on joining
    if (human_.view_delay_s > 0)
      view_delay_s_ = std::min(
          max_view_delay_s,
          human_.view_delay_s *
              (human_.view_delay_spread > 0 ? lognormal_factor(human_.view_delay_spread) : 1.0));
    lookahead_m_ = human_.lookahead_m * lognormal_factor(human_.lookahead_spread);
    if (human_.aim_offset_m > 0)
      aim_offset_m_ = std::normal_distribution<>(0, human_.aim_offset_m)(rng_);
  }
}

void ViewHistory::record(double t_s, const Observation& o) {
  if (!snapshots_.empty() && t_s - snapshots_.back().t_s < 0.01) return;
  auto same = [](const Progress& a, const Progress& b) {
    return a.next_ring == b.next_ring && a.rings_passed == b.rings_passed &&
           a.goal_reached == b.goal_reached && a.collisions == b.collisions && a.fired == b.fired &&
           a.walls.size() == b.walls.size();
  };
  std::shared_ptr<const Progress> progress =
      !snapshots_.empty() && same(*snapshots_.back().progress, o.progress)
          ? snapshots_.back().progress
          : std::make_shared<const Progress>(o.progress);
  snapshots_.push_back({t_s, o.drone, std::move(progress), o.executing});
  // Keep the last one at or before the horizon: it is what a member sees then.
  while (snapshots_.size() > 2 && snapshots_[1].t_s <= t_s - max_view_delay_s)
    snapshots_.pop_front();
}

const ViewHistory::Snapshot* ViewHistory::at(double t_s) const {
  if (snapshots_.empty()) return nullptr;
  auto it = std::upper_bound(snapshots_.begin(), snapshots_.end(), t_s,
                             [](double t, const Snapshot& s) { return t < s.t_s; });
  return it == snapshots_.begin() ? &snapshots_.front() : &*std::prev(it);
}

// The longest reaction: a member looks at most this long before pressing.
constexpr double max_reaction_s = 5.0;

// A gap between votes: the shift interval_min_s plus a draw of the law with
// the rest of this member's mean.
double Bot::gap() {
  const double mean = std::max(0.01, human_.interval_mean_s * pace_ - human_.interval_min_s);
  double g = 0;
  switch (human_.interval_law) {
    case IntervalLaw::exponential: g = exponential(mean); break;
    case IntervalLaw::gamma: {
      const double k = human_.interval_shape;
      g = std::gamma_distribution<>(k, mean / k)(rng_);
      break;
    }
    case IntervalLaw::lognormal: {
      const double sigma = human_.interval_shape;
      g = std::lognormal_distribution<>(std::log(mean) - sigma * sigma / 2, sigma)(rng_);
      break;
    }
  }
  return human_.interval_min_s + g;
}

// Extends the member's timeline (spells, pauses, planned votes) to `until_s`.
void Bot::plan_human(double until_s) {
  for (;;) {
    if (!planning_active_) {
      if (planned_phase_end_s_ > until_s) return;
      const double start = planned_phase_end_s_;  // a spell of voting begins
      planning_active_ = true;
      planned_phase_end_s_ = start + exponential(human_.active_mean_s);
      planned_next_vote_s_ = start + gap();
    } else if (planned_next_vote_s_ < planned_phase_end_s_) {
      if (planned_next_vote_s_ > until_s) return;
      const double reaction = std::min(max_reaction_s, human_.reaction_median_s * reaction_scale_ *
                                                           lognormal_factor(human_.reaction_sigma));
      plan_vote({planned_next_vote_s_ - reaction, planned_next_vote_s_, std::nullopt});
      planned_next_vote_s_ += gap();
    } else {
      const double len = exponential(human_.pause_mean_s);  // the spell ends: a pause
      if (len > human_.leave_after_s)
        absent_.emplace_back(planned_phase_end_s_, planned_phase_end_s_ + len);
      planning_active_ = false;
      planned_phase_end_s_ += len;
    }
  }
}

agg::Action human_judgement(double opening_error_rad, std::optional<double> side_error_rad,
                            std::optional<agg::Action> last, double tolerance_rad,
                            double release_ratio) {
  double e = opening_error_rad;
  if (side_error_rad && std::abs(wrap_angle(*side_error_rad - e)) >= std::numbers::pi / 2)
    e = *side_error_rad;
  const bool holding =
      (last == agg::Action::left && e > 0) || (last == agg::Action::right && e < 0);
  if (std::abs(e) <= (holding ? release_ratio * tolerance_rad : tolerance_rad))
    return agg::Action::forward;
  return e > 0 ? agg::Action::left : agg::Action::right;
}

// Decides every planned vote whose moment to look has come, on what the member
// sees then: the drone as it was view_delay_s_ before.
void Bot::decide_human(double t_s, const Observation& now, const ViewHistory* history) {
  auto seen_at = [&](double t) -> Observation {
    if (history != nullptr && view_delay_s_ > 0)
      if (const ViewHistory::Snapshot* s = history->at(t - view_delay_s_))
        return {now.scenario, *s->progress, s->drone, s->executing};
    return now;
  };
  // A wall has appeared (in what the member sees: walls are never taken away,
  // so only once there are more now): it may keep to its side of it a while.
  if (now.progress.walls.size() > walls_seen_)
    if (const std::size_t seen = seen_at(t_s).progress.walls.size(); seen > walls_seen_) {
      walls_seen_ = seen;
      side_until_s_ = -1;
      if (human_.wall_side_habit > 0 && uniform() < human_.wall_side_habit)
        side_until_s_ = t_s + exponential(human_.wall_search_mean_s);
    }
  std::vector<Planned> repeats;
  for (Planned& p : plan_) {
    if (p.action || p.decide_s > t_s) continue;
    const bool mistake = uniform() < human_.mistake_rate;
    const Observation seen = seen_at(p.decide_s);
    if (mistake) {
      p.action = static_cast<agg::Action>(rng_() % 4);
    } else {
      const Vec2 at = seen.drone.position_m.xy();
      auto error = [&](Vec2 to) {
        return wrap_angle(std::atan2(to.y - at.y, to.x - at.x) - seen.drone.yaw_rad());
      };
      std::optional<double> side_error;
      if (t_s < side_until_s_)
        if (const auto side = seen.scenario.rules().side_target(seen.scenario, seen.progress, at,
                                                                left_, lookahead_m_))
          side_error = error(*side);
      p.action = human_judgement(error(aim_point(seen)), side_error, last_cast_, tolerance_rad_,
                                 release_ratio_);
    }
    if (human_.sees_drone) {
      const bool content = seen.executing && *seen.executing == agg::decision_of(*p.action);
      if (content && uniform() < human_.content_skip) p.skip = true;
      if (!content && uniform() < human_.discontent_repeat)
        repeats.push_back({p.vote_s, p.vote_s + human_.repeat_after_s, p.action});
    }
  }
  for (const Planned& r : repeats) plan_vote(r);
}

// The point the member steers for: its look-ahead on the path, its offset
// beside that (at right angles to its line of sight; none from on the point).
Vec2 Bot::aim_point(const Observation& seen) const {
  const Vec2 target = pursuit_target(seen, lookahead_m_);
  if (aim_offset_m_ == 0) return target;
  const Vec2 sight = target - seen.drone.position_m.xy();
  const double d = norm(sight);
  if (d < 1e-9) return target;
  return target + (aim_offset_m_ / d) * Vec2{-sight.y, sight.x};
}

// Keeps the plan in vote-time order (a repeat may come after votes planned later).
void Bot::plan_vote(const Planned& p) {
  if (plan_.empty() || plan_.back().vote_s <= p.vote_s) {
    plan_.push_back(p);
    return;
  }
  plan_.insert(std::upper_bound(plan_.begin(), plan_.end(), p.vote_s,
                                [](double t, const Planned& q) { return t < q.vote_s; }),
               p);
}

std::optional<agg::Action> Bot::poll(double t_s, const Observation& o, const ViewHistory* history) {
  if (kind_ == BotKind::human) return poll_human(t_s, o, history);
  if (kind_ == BotKind::idle || t_s < next_vote_s_) return std::nullopt;
  // A flooder votes at the rate limit (10/s); everyone else waits U(0.2, 2) s.
  // A sybil, just under it (9/s).
  if (kind_ == BotKind::flooder)
    next_vote_s_ += 0.1;
  else if (kind_ == BotKind::sybil)
    next_vote_s_ += 1.0 / 9;
  else
    next_vote_s_ = t_s + std::uniform_real_distribution<>(0.2, 2.0)(rng_);
  return decide(o);
}

std::optional<agg::Action> Bot::poll_human(double t_s, const Observation& o,
                                           const ViewHistory* history) {
  // Votes are planned ahead (the member looks up to max_reaction_s before pressing).
  plan_human(t_s + max_reaction_s);
  while (!absent_.empty() && absent_.front().second <= t_s) absent_.pop_front();
  present_ = absent_.empty() || t_s < absent_.front().first;
  decide_human(t_s, o, history);
  while (!plan_.empty() && plan_.front().vote_s <= t_s) {
    const Planned p = plan_.front();
    plan_.pop_front();
    if (!p.skip && present_) {  // (a repeat may fall where the member has gone)
      last_cast_ = p.action;
      return p.action;
    }
  }
  return std::nullopt;
}

agg::Action Bot::decide(const Observation& o) {
  if (kind_ == BotKind::random) return static_cast<agg::Action>(rng_() % 4);
  if (kind_ == BotKind::sybil) return agg::Action::backward;
  return pursue(o, kind_ == BotKind::malicious || kind_ == BotKind::flooder);
}

agg::Action Bot::pursue(const Observation& o, bool away) {
  const Vec2 p = o.drone.position_m.xy();
  const Vec2 target = pursuit_target(o);
  double bearing = std::atan2(target.y - p.y, target.x - p.x);
  if (away) bearing += std::numbers::pi;  // away from the path
  const double error = wrap_angle(bearing - o.drone.yaw_rad());
  if (std::abs(error) * multiplier_ > turn_threshold_rad)
    return error > 0 ? agg::Action::left : agg::Action::right;
  return agg::Action::forward;
}

Crowd::Crowd(const std::vector<BotKind>& kinds, std::uint64_t seed, agg::MemberId first_id,
             const HumanModel& human)
    : first_id_(first_id) {
  bots_.reserve(kinds.size());
  for (std::size_t i = 0; i < kinds.size(); ++i)
    bots_.emplace_back(kinds[i], mix(seed * 1000003 + i), human);
  was_present_.reserve(bots_.size());
  for (const Bot& b : bots_) {
    was_present_.push_back(b.present());
    keeps_history_ = keeps_history_ || b.view_delay_s() > 0;
  }
}

void Crowd::poll(Arena& arena) {
  const Observation o{arena.scenario(), arena.progress(), arena.drone(), arena.executing()};
  const double t = arena.time_s();
  if (keeps_history_) history_.record(t, o);
  for (std::size_t i = 0; i < bots_.size(); ++i) {
    const auto id = first_id_ + static_cast<agg::MemberId>(i);
    const std::optional<agg::Action> a = bots_[i].poll(t, o, keeps_history_ ? &history_ : nullptr);
    // A member who was present and is not now has disconnected; one who comes
    // back simply votes again (the aggregators take that vote as the return).
    const bool present = bots_[i].present();
    if (was_present_[i] && !present) arena.member_left(id);
    was_present_[i] = present;
    if (a) arena.submit_vote(id, *a);
  }
}

}  // namespace crowddrone::sim
