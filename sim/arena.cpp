#include "sim/arena.hpp"

#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>

namespace crowddrone::sim {

std::string_view to_string(EventKind k) {
  switch (k) {
    case EventKind::ring_passed: return "ring_passed";
    case EventKind::wall_spawned: return "wall_spawned";
    case EventKind::goal_reached: return "goal_reached";
    case EventKind::collision: return "collision";
    case EventKind::member_left: return "member_left";
  }
  return "?";
}

namespace {
// Collisions closer together than this are one collision (the drone scraping along a wall).
constexpr double collision_debounce_s = 0.5;

std::string fmt(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.3f", v);
  return buf;
}
std::mt19937_64 section_coin(std::uint64_t seed) {
  return std::mt19937_64(seed ^ 0x9E3779B97F4A7C15ull);
}

// The trigger (if any) that a drone at x fires now, given what has fired.
std::optional<std::size_t> trigger_at(const Scenario& s, const std::vector<bool>& fired, double x) {
  for (std::size_t i = 0; i < s.triggers.size(); ++i)
    if (!fired[i] && x >= s.triggers[i].x0_m && x <= s.triggers[i].x1_m) return i;
  return std::nullopt;
}

}  // namespace

std::vector<Box> walls_along(const Scenario& s, const std::vector<Vec2>& trail,
                             std::uint64_t seed) {
  std::mt19937_64 coin = section_coin(seed);
  std::vector<bool> fired(s.triggers.size(), false);
  std::vector<Box> walls;
  for (const Vec2& p : trail) {
    while (auto i = trigger_at(s, fired, p.x)) {
      fired[*i] = true;
      for (const Box& b : s.wall_sections(s.triggers[*i], p.y, static_cast<int>(coin() & 1u)))
        walls.push_back(b);
    }
  }
  return walls;
}

// Figure of eight: the drone starts between rings 1 and 2, facing ring 2.
std::size_t first_ring(const Scenario& s) {
  if (s.path.empty()) return 0;
  const std::vector<Vec2> pts = s.optimal_path();
  const Vec2 facing{std::cos(s.start_yaw_rad), std::sin(s.start_yaw_rad)};
  std::size_t best = 0;
  double best_d = 1e300;
  for (std::size_t i = 0; i < pts.size(); ++i) {
    const Vec2 a = pts[i], b = pts[(i + 1) % pts.size()];
    if (dot(b - a, facing) <= 0) continue;
    const double d = distance_to_segment(s.start, a, b);
    if (d < best_d) {
      best_d = d;
      best = (i + 1) % pts.size();
    }
  }
  return best;
}

std::string validate(const ArenaConfig& c) {
  struct Range {
    const char* field;
    double value, lo, hi;
  };
  for (const Range& r : {Range{"dt_s", c.dt_s, 0.0001, 0.01}, Range{"hold_s", c.hold_s, 0.01, 600},
                         Range{"max_speed_mps", c.max_speed_mps, 0.01, 5},
                         Range{"max_yaw_rate_rps", c.max_yaw_rate_rps, 0.01, 5},
                         Range{"sample_hz", c.sample_hz, 20, 1000},
                         Range{"weights_every_s", c.weights_every_s, 0.01, 3600}}) {
    if (std::isfinite(r.value) && r.value >= r.lo && r.value <= r.hi) continue;
    std::ostringstream out;
    out << r.field << ": expected a number in [" << r.lo << ", " << r.hi << "]";
    return out.str();
  }
  return {};
}

Arena::Arena(const Scenario& scenario, std::unique_ptr<agg::Aggregator> aggregator,
             const ArenaConfig& config, ArenaObserver* observer)
    : scenario_(scenario),
      aggregator_(std::move(aggregator)),
      config_(config),
      observer_(observer),
      physics_(config.drone, scenario.start, scenario.start_yaw_rad, scenario.start_on_ground,
               scenario.altitude_m, static_cast<unsigned long>(config.seed)),
      coin_(section_coin(config.seed)) {
  if (std::string why = validate(config); !why.empty()) throw std::invalid_argument(why);
  for (const Box& wall : scenario.boundary_walls()) physics_.add_wall(wall);
  progress_.fired.assign(scenario.triggers.size(), false);
  progress_.next_ring = first_ring(scenario);
  sample_every_ = std::max<std::int64_t>(1, std::llround(1.0 / (config.sample_hz * config.dt_s)));
  weights_every_ = std::max<std::int64_t>(1, std::llround(config.weights_every_s / config.dt_s));
  pending_.reserve(64);
  record_sample(0.0);
}

void Arena::submit_vote(agg::MemberId member, agg::Action action) {
  pending_.push_back({member, action, false});
}

void Arena::member_left(agg::MemberId member) { pending_.push_back({member, {}, true}); }

void Arena::decide(double t_s, agg::Decision d) {
  current_ = DecisionRecord{t_s, d};
  if (observer_ != nullptr) observer_->on_decision(*current_);
}

void Arena::step() {
  const double t = time_s();
  aggregator_->advance(t, *this);
  // Departures at a step come before its votes, so that a stored log (votes
  // and events in separate tables) replays in the same order.
  for (const Pending& p : pending_) {
    if (!p.leave) continue;
    aggregator_->leave(t, p.member, *this);
    if (observer_ != nullptr)
      observer_->on_event({t, EventKind::member_left, static_cast<int>(p.member), "{}"});
  }
  for (const Pending& p : pending_) {
    if (p.leave) continue;
    if (observer_ != nullptr) observer_->on_vote({t, p.member, p.action});
    aggregator_->vote(t, p.member, p.action, *this);
  }
  pending_.clear();

  // The hold rule: the newest decision runs until `hold` has passed.
  executing_.reset();
  if (current_ && t - current_->t_s < config_.hold_s) executing_ = current_->decision;
  Command command;
  if (executing_) {
    command.forward_mps = executing_->linear * config_.max_speed_mps;
    command.yaw_rate_rps = executing_->angular * config_.max_yaw_rate_rps;
  }

  const Vec3 before = physics_.state().position_m;
  physics_.step(command, config_.dt_s);
  ++steps_;
  const double after_t = time_s();
  detect_events(before, physics_.state().position_m, after_t);
  if (steps_ % sample_every_ == 0) record_sample(after_t);
  if (observer_ != nullptr && steps_ % weights_every_ == 0)
    observer_->on_weights(after_t, aggregator_->snapshot());
}

void Arena::record_sample(double t_s) {
  if (observer_ == nullptr) return;
  const DroneState& s = physics_.state();
  Sample sample;
  sample.t_s = t_s;
  sample.position_m = s.position_m;
  sample.yaw_rad = s.yaw_rad();
  sample.velocity_mps = s.velocity_mps;
  sample.yaw_rate_rps = s.yaw_rate_rps();
  sample.executing = executing_.has_value();
  if (executing_) sample.executed = *executing_;
  observer_->on_sample(sample);
}

void Arena::detect_events(Vec3 before, Vec3 after, double t_s) {
  auto emit = [&](EventKind kind, int index, std::string data) {
    if (observer_ != nullptr) observer_->on_event({t_s, kind, index, std::move(data)});
  };

  if (physics_.touching_wall()) {
    if (t_s - last_touch_s_ > collision_debounce_s) {
      ++progress_.collisions;
      emit(EventKind::collision, progress_.collisions,
           "{\"x\":" + fmt(after.x) + ",\"y\":" + fmt(after.y) + "}");
    }
    last_touch_s_ = t_s;
  }

  if (scenario_.kind == ScenarioKind::figure_of_eight) {
    // Passed when the step's segment crosses the next ring's disc, either way.
    const Ring& ring =
        scenario_.rings[static_cast<std::size_t>(scenario_.path[progress_.next_ring])];
    const Vec2 n = ring.normal();
    const double s0 = dot(before.xy() - ring.centre.xy(), n);
    const double s1 = dot(after.xy() - ring.centre.xy(), n);
    if ((s0 < 0) != (s1 < 0) && s0 != s1) {
      const double k = s0 / (s0 - s1);
      const Vec3 q{before.x + k * (after.x - before.x), before.y + k * (after.y - before.y),
                   before.z + k * (after.z - before.z)};
      const double off = std::hypot(q.x - ring.centre.x, q.y - ring.centre.y, q.z - ring.centre.z);
      if (off <= scenario_.ring_radius_m) {
        ++progress_.rings_passed;
        emit(EventKind::ring_passed, ring.id,
             "{\"path_index\":" + std::to_string(progress_.next_ring) +
                 ",\"passed\":" + std::to_string(progress_.rings_passed) + "}");
        progress_.next_ring = (progress_.next_ring + 1) % scenario_.path.size();
      }
    }
    return;
  }

  while (auto fire = trigger_at(scenario_, progress_.fired, after.x)) {
    const std::size_t i = *fire;
    const Trigger& trig = scenario_.triggers[i];
    progress_.fired[i] = true;
    const int coin = static_cast<int>(coin_() & 1u);
    std::string ys;
    for (const Box& b : scenario_.wall_sections(trig, after.y, coin)) {
      physics_.add_wall(b);
      progress_.walls.push_back(b);
      ys += (ys.empty() ? "" : ",") + fmt(b.centre.y);
    }
    emit(EventKind::wall_spawned, static_cast<int>(i),
         "{\"x\":" + fmt(trig.spawn_x_m) + ",\"sections_y\":[" + ys + "]}");
  }
  if (!progress_.goal_reached && scenario_.goal_region.contains(after.xy())) {
    progress_.goal_reached = true;
    emit(EventKind::goal_reached, 0, "{}");
  }
}

double Arena::distance_to_target_m() const {
  const Vec2 p = physics_.state().position_m.xy();
  if (scenario_.kind == ScenarioKind::dynamic_blocked_path) return norm(scenario_.goal - p);
  const Ring& ring = scenario_.rings[static_cast<std::size_t>(scenario_.path[progress_.next_ring])];
  return norm(ring.centre.xy() - p);
}

}  // namespace crowddrone::sim
