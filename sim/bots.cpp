#include "sim/bots.hpp"

#include <charconv>
#include <cmath>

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

// The point `dist` metres along an open polyline from its first point (its
// last point when the polyline is shorter).
Vec2 walk(const std::vector<Vec2>& pts, double dist) {
  for (std::size_t i = 0; i + 1 < pts.size(); ++i) {
    const double len = norm(pts[i + 1] - pts[i]);
    if (len >= dist) return pts[i] + (len > 0 ? dist / len : 0.0) * (pts[i + 1] - pts[i]);
    dist -= len;
  }
  return pts.back();
}

// The middle of the widest free interval of the corridor at a wall.
double gap_centre(const Scenario& s, const std::vector<Box>& walls, double wall_x, double drone_y) {
  std::vector<std::pair<double, double>> blocked;
  for (const Box& b : walls)
    if (std::abs(b.centre.x - wall_x) < 1e-9)
      blocked.push_back({b.centre.y - b.size.y / 2, b.centre.y + b.size.y / 2});
  std::sort(blocked.begin(), blocked.end());
  double best_width = -1, best = drone_y, y = s.interior.y0;
  auto consider = [&](double lo, double hi) {
    const double w = hi - lo;
    const double c = (lo + hi) / 2;
    if (w > best_width + 1e-9 ||
        (std::abs(w - best_width) <= 1e-9 && std::abs(c - drone_y) < std::abs(best - drone_y))) {
      best_width = w;
      best = c;
    }
  };
  for (auto [lo, hi] : blocked) {
    if (lo > y) consider(y, lo);
    y = std::max(y, hi);
  }
  if (y < s.interior.y1) consider(y, s.interior.y1);
  return best;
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
  }
  return "?";
}

std::vector<BotKind> parse_crowd(const std::string& spec) {
  const std::string valid =
      " (valid kinds: optimal, random, malicious, idle, human, flooder; e.g. "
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
    else
      throw std::invalid_argument("unknown crowd member kind '" + name + "'" + valid);
    int count = 1;
    if (colon != std::string::npos) {
      const std::string n = item.substr(colon + 1);
      auto [ptr, ec] = std::from_chars(n.data(), n.data() + n.size(), count);
      if (ec != std::errc{} || ptr != n.data() + n.size() || count < 0 || count > 100000)
        throw std::invalid_argument("bad count '" + n + "' for '" + name +
                                    "' (expected a whole number 0..100000)");
    }
    out.insert(out.end(), static_cast<std::size_t>(count), kind);
    pos = comma + 1;
  }
  return out;
}

Vec2 pursuit_target(const Observation& o, double lookahead_m) {
  const Vec2 p = o.drone.position_m.xy();
  const Scenario& s = o.scenario;
  if (s.kind == ScenarioKind::figure_of_eight) {
    // Follow the path segment that leads to the next ring (so the crossing
    // in the middle of the eight never confuses the two loops), and never aim
    // past that ring before it has been flown through.
    const std::size_t n = s.path.size();
    const std::size_t to = o.progress.next_ring;
    const Vec2 a = s.rings[static_cast<std::size_t>(s.path[(to + n - 1) % n])].centre.xy();
    const Vec2 b = s.rings[static_cast<std::size_t>(s.path[to])].centre.xy();
    double along = 0;
    distance_to_segment(p, a, b, &along);
    const double length = norm(b - a);
    const double ahead = std::min(1.0, along + (length > 0 ? lookahead_m / length : 1.0));
    return a + ahead * (b - a);
  }
  // Blocked path: through the gap of every wall ahead, then the goal.
  std::vector<Vec2> pts{p};
  std::vector<double> done;
  for (const Box& b : o.progress.walls) {
    const double x = b.centre.x;
    bool seen = false;
    for (double d : done) seen = seen || d == x;
    if (seen) continue;
    done.push_back(x);
    const double half = b.size.x / 2;
    if (p.x > x + half + 0.5) continue;  // behind us
    const double y = gap_centre(s, o.progress.walls, x, p.y);
    if (p.x < x - half - 1.0) pts.push_back({x - half - 1.0, y});
    pts.push_back({x + half + 1.0, y});
  }
  pts.push_back(s.goal);
  return walk(pts, lookahead_m);
}

Bot::Bot(BotKind kind, std::uint64_t seed) : kind_(kind), rng_(seed) {
  multiplier_ = std::uniform_real_distribution<>(1.0, 3.0)(rng_);
  next_vote_s_ = std::uniform_real_distribution<>(0.2, 2.0)(rng_);
  if (kind_ == BotKind::flooder) next_vote_s_ = 0.1;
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
  next_vote_s_ = kind_ == BotKind::flooder ? next_vote_s_ + 0.1
                                           : t_s + std::uniform_real_distribution<>(0.2, 2.0)(rng_);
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
}

void Crowd::poll(Arena& arena) {
  const Observation o{arena.scenario(), arena.progress(), arena.drone()};
  const double t = arena.time_s();
  for (std::size_t i = 0; i < bots_.size(); ++i)
    if (auto a = bots_[i].poll(t, o))
      arena.submit_vote(first_id_ + static_cast<agg::MemberId>(i), *a);
}

}  // namespace crowddrone::sim
