#include "sim/bots.hpp"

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

std::vector<BotKind> parse_crowd(const std::string& spec) {
  const std::string valid =
      " (valid kinds: optimal, random, malicious, idle, human, flooder, sybil; e.g. "
      "optimal:5,malicious:1)";
  std::vector<BotKind> out;
  if (spec.empty()) throw std::invalid_argument("empty crowd spec" + valid);
  std::size_t pos = 0;
  while (pos <= spec.size()) {
    const std::size_t comma = std::min(spec.find(',', pos), spec.size());
    const std::string item = spec.substr(pos, comma - pos);
    const std::size_t colon = item.find(':');
    const std::string name = item.substr(0, colon);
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
  return out;
}

Vec2 pursuit_target(const Observation& o, double lookahead_m) {
  return o.scenario.rules().pursuit_target(o.scenario, o.progress, o.drone.position_m.xy(),
                                           lookahead_m);
}

Bot::Bot(BotKind kind, std::uint64_t seed) : kind_(kind), rng_(seed) {
  multiplier_ = std::uniform_real_distribution<>(1.0, 3.0)(rng_);
  next_vote_s_ = std::uniform_real_distribution<>(0.2, 2.0)(rng_);
  if (kind_ == BotKind::flooder) next_vote_s_ = 0.1;
  if (kind_ == BotKind::sybil) next_vote_s_ = std::uniform_real_distribution<>(0, 1.0 / 9)(rng_);
  if (kind_ == BotKind::human) {
    const bool late = std::uniform_real_distribution<>(0, 1)(rng_) < human_.late_join_fraction;
    const double join =
        late ? std::uniform_real_distribution<>(0, human_.late_join_max_s)(rng_) : 0;
    present_ = !late;
    active_ = !late;
    phase_end_s_ = late ? join : exponential(human_.active_mean_s);
    next_vote_s_ = join + exponential(human_.interval_mean_s);
  }
}

std::optional<agg::Action> Bot::poll(double t_s, const Observation& o) {
  if (kind_ == BotKind::human) return poll_human(t_s, o);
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

std::optional<agg::Action> Bot::poll_human(double t_s, const Observation& o) {
  // Alternate spells of voting and pauses; a long pause is a departure.
  while (t_s >= phase_end_s_) {
    active_ = !active_;
    const double len = exponential(active_ ? human_.active_mean_s : human_.pause_mean_s);
    if (active_) {
      present_ = true;
      next_vote_s_ = phase_end_s_ + exponential(human_.interval_mean_s);
    } else {
      present_ = len < human_.leave_after_s;
      pending_.clear();
    }
    phase_end_s_ += len;
  }
  if (!active_) return std::nullopt;
  // Decisions come at the member's own pace; each is voted after a reaction
  // delay, so the vote reflects what the member saw then.
  if (t_s >= next_vote_s_) {
    const double delay = human_.reaction_median_s *
                         std::exp(human_.reaction_sigma * std::normal_distribution<>(0, 1)(rng_));
    const bool mistake = std::uniform_real_distribution<>(0, 1)(rng_) < human_.mistake_rate;
    pending_.emplace_back(t_s + delay,
                          mistake ? static_cast<agg::Action>(rng_() % 4) : pursue(o, false));
    next_vote_s_ = t_s + std::max(0.15, exponential(human_.interval_mean_s));
  }
  if (!pending_.empty() && t_s >= pending_.front().first) {
    const agg::Action a = pending_.front().second;
    pending_.pop_front();
    return a;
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

Crowd::Crowd(const std::vector<BotKind>& kinds, std::uint64_t seed, agg::MemberId first_id)
    : first_id_(first_id) {
  bots_.reserve(kinds.size());
  for (std::size_t i = 0; i < kinds.size(); ++i)
    bots_.emplace_back(kinds[i], mix(seed * 1000003 + i));
  was_present_.reserve(bots_.size());
  for (const Bot& b : bots_) was_present_.push_back(b.present());
}

void Crowd::poll(Arena& arena) {
  const Observation o{arena.scenario(), arena.progress(), arena.drone()};
  const double t = arena.time_s();
  for (std::size_t i = 0; i < bots_.size(); ++i) {
    const auto id = first_id_ + static_cast<agg::MemberId>(i);
    const std::optional<agg::Action> a = bots_[i].poll(t, o);
    // A member who was present and is not now has disconnected; one who comes
    // back simply votes again (the aggregators take that vote as the return).
    const bool present = bots_[i].present();
    if (was_present_[i] && !present) arena.member_left(id);
    was_present_[i] = present;
    if (a) arena.submit_vote(id, *a);
  }
}

}  // namespace crowddrone::sim
