// The quadcopter's cascaded flight controller, in the lineage of
// tum_simulator's quadrotor_simple_controller: a velocity command (forward
// speed, yaw rate) -> desired acceleration (velocity P loop with drag
// feed-forward, altitude hold) -> desired thrust direction -> body torques
// (attitude PD) and collective thrust. No ODE here: it maps a state to the
// forces the physics applies, so it can be tested and reasoned about alone.
#pragma once

#include <array>

#include "sim/geometry.hpp"

namespace crowddrone::sim {

/// The airframe: AR.Drone 2.0-like with its indoor hull.
struct DroneParams {
  double mass_kg = 0.45;                         ///< AR.Drone 2.0 with indoor hull: 420-480 g
  Vec3 inertia_kgm2 = {0.0089, 0.0089, 0.0168};  ///< principal moments about body x, y, z
  Vec3 size_m = {0.52, 0.52, 0.12};              ///< collision box: hull span and height
  double drag_ns_per_m = 0.15;                   ///< linear air drag, N per m/s
  double max_tilt_rad = 0.35;               ///< 20 degrees: caps horizontal accel at ~3.6 m/s^2
  double max_thrust_n = 2.5 * 0.45 * 9.81;  ///< thrust-to-weight 2.5
  double max_climb_mps = 1.0;
  // Gains (per second or per second squared, as the loop's units imply).
  double k_velocity = 2.0;    ///< 1/s: speed error -> acceleration
  double k_altitude = 1.5;    ///< 1/s: altitude error -> climb rate
  double k_climb = 5.0;       ///< 1/s: climb-rate error -> vertical acceleration
  double ki_climb = 1.0;      ///< 1/s^2: integral of the climb-rate error
  double k_attitude = 150.0;  ///< 1/s^2: tilt error (rad) -> angular acceleration
  double d_attitude = 22.0;   ///< 1/s: body rate -> angular acceleration (damping ratio ~0.9)
  double k_yaw_rate = 8.0;    ///< 1/s: yaw-rate error -> angular acceleration
};

/// What the controller is asked for: the executed decision, scaled.
struct Command {
  double forward_mps = 0;   ///< along the heading, in the horizontal plane
  double yaw_rate_rps = 0;  ///< counter-clockwise positive
};

/// The drone's state as the physics reports it (world frame unless noted).
struct DroneState {
  Vec3 position_m;
  Vec3 velocity_mps;
  std::array<double, 9> rotation{1, 0, 0, 0, 1, 0, 0, 0, 1};  ///< body->world, row-major 3x3
  Vec3 angular_velocity_rps;                                  ///< world frame
  double yaw_rad() const;
  double forward_speed_mps() const;  ///< velocity along the heading
  double yaw_rate_rps() const { return angular_velocity_rps.z; }
};

struct ControlOutput {
  double thrust_n = 0;  ///< along body z
  Vec3 torque_nm;       ///< body frame
};

/// Integrator state carried from step to step (reset at the start of a run).
struct ControllerMemory {
  double climb_integral = 0;
};

/// One control step. `altitude_m` is the height to hold; dt in seconds.
ControlOutput control(const DroneParams& p, const DroneState& s, const Command& c,
                      double altitude_m, double dt_s, ControllerMemory& memory);

}  // namespace crowddrone::sim
