// Physical facts about the quadcopter (STYLE.md: test physics, not outputs).
#include <catch2/catch.hpp>
#include <cmath>

#include "sim/physics.hpp"

using namespace crowddrone::sim;

namespace {

constexpr double dt = 0.001;

// Runs `seconds` of simulation with a fixed command; calls check(physics, t) after each step.
template <class F>
void fly(Physics& p, const Command& c, double seconds, F&& check) {
  const long steps = std::lround(seconds / dt);
  for (long i = 0; i < steps; ++i) {
    p.step(c, dt);
    check(p, (i + 1) * dt);
  }
}
void fly(Physics& p, const Command& c, double seconds) {
  fly(p, c, seconds, [](const Physics&, double) {});
}

}  // namespace

TEST_CASE("take-off from the ground, then a hover holds 1.3 m within 5 cm for 60 s", "[sim]") {
  Physics p(DroneParams{}, {0, 0}, 0.3, /*on_ground=*/true, 1.3, 1);
  CHECK(p.state().position_m.z == Approx(0.06));
  fly(p, {}, 5.0);  // take-off
  double lo = 1e9, hi = -1e9, drift = 0;
  fly(p, {}, 60.0, [&](const Physics& q, double) {
    lo = std::min(lo, q.state().position_m.z);
    hi = std::max(hi, q.state().position_m.z);
    drift = std::max(drift, norm(q.state().position_m.xy()));
  });
  INFO("altitude range " << lo << " .. " << hi);
  CHECK(lo > 1.25);
  CHECK(hi < 1.35);
  CHECK(drift < 0.05);  // and it stays where it took off
}

TEST_CASE("a forward command reaches 90% of the commanded speed within 2 s", "[sim]") {
  Physics p(DroneParams{}, {0, 0}, 0.7, false, 1.3, 1);
  fly(p, {}, 3.0);
  double reached = -1;
  fly(p, {1.0, 0}, 4.0, [&](const Physics& q, double t) {
    if (reached < 0 && q.state().forward_speed_mps() >= 0.9) reached = t;
  });
  INFO("90% of 1 m/s after " << reached << " s");
  CHECK(reached > 0.2);  // it must accelerate, not jump
  CHECK(reached <= 2.0);
  CHECK(p.state().forward_speed_mps() == Approx(1.0).margin(0.03));  // and settles there
  // It moved along its heading (yaw 0.7), not sideways.
  const Vec2 v{p.state().velocity_mps.x, p.state().velocity_mps.y};
  CHECK(std::atan2(v.y, v.x) == Approx(0.7).margin(0.02));
  // It tilts to accelerate: nose down while flying forward at speed is small,
  // and it brakes to a stop within 3 s of the command ending.
  fly(p, {}, 3.0);
  CHECK(std::abs(p.state().forward_speed_mps()) < 0.05);
}

TEST_CASE("the yaw rate reaches the command within 1 s", "[sim]") {
  Physics p(DroneParams{}, {0, 0}, 0, false, 1.3, 1);
  fly(p, {}, 2.0);
  double reached = -1;
  fly(p, {0, 1.0}, 2.0, [&](const Physics& q, double t) {
    if (reached < 0 && q.state().yaw_rate_rps() >= 0.95) reached = t;
  });
  INFO("95% of 1 rad/s after " << reached << " s");
  CHECK(reached > 0);
  CHECK(reached <= 1.0);
  CHECK(p.state().yaw_rate_rps() == Approx(1.0).margin(0.02));
  fly(p, {0, -1.0}, 2.0);
  CHECK(p.state().yaw_rate_rps() == Approx(-1.0).margin(0.02));
  CHECK(p.state().position_m.z == Approx(1.3).margin(0.05));
}

// The largest world x of the hull box's eight corners.
double front_x(const Physics& p) {
  const auto& R = p.state().rotation;
  const Vec3 h{p.params().size_m.x / 2, p.params().size_m.y / 2, p.params().size_m.z / 2};
  double best = -1e9;
  for (double sx : {-1.0, 1.0})
    for (double sy : {-1.0, 1.0})
      for (double sz : {-1.0, 1.0})
        best = std::max(
            best, p.state().position_m.x + R[0] * sx * h.x + R[1] * sy * h.y + R[2] * sz * h.z);
  return best;
}

TEST_CASE("the drone never penetrates a wall at full speed", "[sim]") {
  // 1 m/s is the default full speed; 2 and 3 m/s overdrive it with a steeper tilt.
  for (double speed : {1.0, 2.0, 3.0}) {
    DroneParams params;
    if (speed > 1.0) params.max_tilt_rad = 0.6;
    Physics p(params, {0, 0}, 0, false, 1.3, 1);
    const Box wall{{3.0, 0, 1.5}, {0.2, 6, 3}};
    p.add_wall(wall);
    const double face = wall.centre.x - wall.size.x / 2;
    double max_front = -1e9, top_speed = 0;
    bool touched = false;
    fly(p, {speed, 0}, 15.0, [&](const Physics& q, double) {
      max_front = std::max(max_front, front_x(q));
      top_speed = std::max(top_speed, q.state().forward_speed_mps());
      touched = touched || q.touching_wall();
    });
    INFO("speed " << speed << ": hull front reached " << max_front << ", wall face at " << face);
    CHECK(touched);
    CHECK(top_speed > 0.9 * speed);
    CHECK(max_front < face + 0.01);  // soft contact allows at most 1 cm
    if (speed == 1.0) {
      // At its own full speed it leans on the wall and keeps flying.
      CHECK(p.state().position_m.z == Approx(1.3).margin(0.05));
      CHECK(p.state().rotation[8] > std::cos(0.4));
    }
  }
}
