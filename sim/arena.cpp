#include "sim/arena.hpp"

#include <cmath>
#include <nlohmann/json.hpp>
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

std::mt19937_64 section_coin(std::uint64_t seed) {
  return std::mt19937_64(seed ^ 0x9E3779B97F4A7C15ull);
}

}  // namespace

std::vector<Box> walls_along(const Scenario& s, const std::vector<Vec2>& trail,
                             std::uint64_t seed) {
  // The rules' own steps along the trail, with the arena's coin and no physics.
  struct Replay final : StepEffects {
    std::mt19937_64 coin;
    explicit Replay(std::uint64_t run_seed) : coin(section_coin(run_seed)) {}
    void emit(EventKind /*kind*/, int /*index*/, std::string /*data*/) override {}
    void add_wall(const Box& /*wall*/) override {}
    int toss() override { return static_cast<int>(coin() & 1u); }
  } replay(seed);
  const ScenarioRules& rules = s.rules();
  Progress p;
  rules.start(s, p);
  Vec3 before{s.start.x, s.start.y, s.altitude_m};
  for (const Vec2& q : trail) {
    const Vec3 after{q.x, q.y, s.altitude_m};
    rules.step(s, p, before, after, replay);
    before = after;
  }
  return p.walls;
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
      rules_(&scenario.rules()),
      aggregator_(std::move(aggregator)),
      config_(config),
      observer_(observer),
      physics_(config.drone, scenario.start, scenario.start_yaw_rad, scenario.start_on_ground,
               scenario.altitude_m, static_cast<unsigned long>(config.seed)),
      coin_(section_coin(config.seed)) {
  if (std::string why = validate(config); !why.empty()) throw std::invalid_argument(why);
  for (const Box& wall : scenario.boundary_walls()) physics_.add_wall(wall);
  rules_->start(scenario, progress_);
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
  if (current_ && t - current_->t_s < config_.hold_s && !held_) executing_ = current_->decision;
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
  if (physics_.touching_wall()) {
    if (t_s - last_touch_s_ > collision_debounce_s) {
      ++progress_.collisions;
      if (observer_ != nullptr)
        observer_->on_event(
            {t_s, EventKind::collision, progress_.collisions,
             nlohmann::json{{"x", event_number(after.x)}, {"y", event_number(after.y)}}.dump()});
    }
    last_touch_s_ = t_s;
  }

  event_t_s_ = t_s;
  rules_->step(scenario_, progress_, before, after, *this);
}

void Arena::emit(EventKind kind, int index, std::string data) {
  if (observer_ != nullptr) observer_->on_event({event_t_s_, kind, index, std::move(data)});
}

void Arena::add_wall(const Box& wall) { physics_.add_wall(wall); }

int Arena::toss() { return static_cast<int>(coin_() & 1u); }

double Arena::distance_to_target_m() const {
  return rules_->distance_to_target_m(scenario_, progress_, physics_.state().position_m.xy());
}

}  // namespace crowddrone::sim
