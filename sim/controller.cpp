#include "sim/controller.hpp"

#include <algorithm>

namespace crowddrone::sim {

namespace {
constexpr double g = 9.81;

struct V3 {
  double x, y, z;
};
V3 cross(V3 a, V3 b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
double dot(V3 a, V3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
// R^T v: a world vector in the body frame.
V3 to_body(const std::array<double, 9>& R, V3 v) {
  return {R[0] * v.x + R[3] * v.y + R[6] * v.z, R[1] * v.x + R[4] * v.y + R[7] * v.z,
          R[2] * v.x + R[5] * v.y + R[8] * v.z};
}
}  // namespace

double DroneState::yaw_rad() const { return std::atan2(rotation[3], rotation[0]); }

double DroneState::forward_speed_mps() const {
  const double yaw = yaw_rad();
  return velocity_mps.x * std::cos(yaw) + velocity_mps.y * std::sin(yaw);
}

ControlOutput control(const DroneParams& p, const DroneState& s, const Command& c,
                      double altitude_m, double dt_s, ControllerMemory& memory) {
  const auto& R = s.rotation;
  const double yaw = s.yaw_rad();
  const Vec2 heading{std::cos(yaw), std::sin(yaw)}, left{-std::sin(yaw), std::cos(yaw)};
  const Vec2 v{s.velocity_mps.x, s.velocity_mps.y};

  // Velocity loop in the heading frame: reach the commanded forward speed,
  // cancel sideways drift; feed forward the drag of the commanded speed.
  const double a_fwd = p.k_velocity * (c.forward_mps - dot(v, heading)) +
                       p.drag_ns_per_m / p.mass_kg * c.forward_mps;
  const double a_lat = p.k_velocity * (0.0 - dot(v, left));
  Vec2 a_h = a_fwd * heading + a_lat * left;
  const double a_max = g * std::tan(p.max_tilt_rad);
  if (const double n = norm(a_h); n > a_max) a_h = (a_max / n) * a_h;

  // Altitude hold: a climb rate towards the altitude, then a vertical acceleration.
  const double climb =
      std::clamp(p.k_altitude * (altitude_m - s.position_m.z), -p.max_climb_mps, p.max_climb_mps);
  const double climb_error = climb - s.velocity_mps.z;
  memory.climb_integral = std::clamp(memory.climb_integral + climb_error * dt_s, -1.0, 1.0);
  const double a_z = p.k_climb * climb_error + p.ki_climb * memory.climb_integral;

  // The thrust direction that gives the desired acceleration against gravity.
  const V3 a_des{a_h.x, a_h.y, g + a_z};
  const double a_len = std::sqrt(dot(a_des, a_des));
  const V3 z_des{a_des.x / a_len, a_des.y / a_len, a_des.z / a_len};
  const V3 z_body{R[2], R[5], R[8]};

  ControlOutput out;
  out.thrust_n = std::clamp(p.mass_kg * dot(a_des, z_body), 0.0, p.max_thrust_n);

  // Attitude PD on the tilt error (the axis that turns body z onto z_des), and
  // a P loop on the yaw rate.
  const V3 e = to_body(R, cross(z_body, z_des));
  const V3 w =
      to_body(R, {s.angular_velocity_rps.x, s.angular_velocity_rps.y, s.angular_velocity_rps.z});
  out.torque_nm = {p.inertia_kgm2.x * (p.k_attitude * e.x - p.d_attitude * w.x),
                   p.inertia_kgm2.y * (p.k_attitude * e.y - p.d_attitude * w.y),
                   p.inertia_kgm2.z * p.k_yaw_rate * (c.yaw_rate_rps - w.z)};
  return out;
}

}  // namespace crowddrone::sim
