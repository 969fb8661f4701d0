// The quadcopter as one ODE rigid body among static walls.
//
// Owns the ODE world, a space of static geometry (the floor and every wall)
// and the drone's body and collision box; every handle is released by its
// unique_ptr deleter. Deterministic: fixed dt, no ODE threading, and
// dRandSetSeed at construction, so the same inputs give a bit-identical run.
#pragma once

#include <memory>
#include <vector>

#include "sim/controller.hpp"
#include "sim/geometry.hpp"

// ODE's handle types, declared here so that only physics.cpp includes ode.h.
struct dxWorld;
struct dxSpace;
struct dxBody;
struct dxGeom;
struct dxJointGroup;

namespace crowddrone::sim {

class Physics {
 public:
  /// The drone starts at (start, on the ground or at `altitude_m`) facing `yaw`.
  Physics(const DroneParams& params, Vec2 start, double yaw_rad, bool on_ground, double altitude_m,
          unsigned long seed);
  ~Physics();
  Physics(const Physics&) = delete;
  Physics& operator=(const Physics&) = delete;

  /// Adds a static box that the drone collides with (a wall).
  void add_wall(const Box& box);

  /// One step of dt seconds: controller -> forces -> collisions -> integration.
  void step(const Command& command, double dt_s);

  const DroneState& state() const { return state_; }
  const DroneParams& params() const { return params_; }
  /// Whether the drone touched a wall (not the floor) during the last step.
  bool touching_wall() const { return touching_wall_; }

 private:
  struct Deleter {
    void operator()(dxWorld*) const;
    void operator()(dxSpace*) const;
    void operator()(dxJointGroup*) const;
    void operator()(dxGeom*) const;
  };
  static void near_callback(void* self, dxGeom* a, dxGeom* b);
  void read_state();

  DroneParams params_;
  double altitude_m_;
  std::unique_ptr<dxWorld, Deleter> world_;
  std::unique_ptr<dxSpace, Deleter> statics_;  // owns the floor and the walls
  std::unique_ptr<dxJointGroup, Deleter> contacts_;
  std::unique_ptr<dxGeom, Deleter> hull_;  // the drone's collision box
  dxBody* body_ = nullptr;                 // destroyed with the world
  dxGeom* floor_ = nullptr;
  DroneState state_;
  ControllerMemory memory_;
  bool touching_wall_ = false;
};

}  // namespace crowddrone::sim
