#include "sim/physics.hpp"

#include <ode/ode.h>

#include <mutex>

namespace crowddrone::sim {

namespace {

void init_ode_once() {
  static std::once_flag once;
  std::call_once(once, [] { dInitODE2(0); });
  // Each thread that steps a world needs ODE's per-thread data; idempotent.
  dAllocateODEDataForThread(dAllocateMaskAll);
}

constexpr int max_contacts = 8;

}  // namespace

void Physics::Deleter::operator()(dxWorld* w) const { dWorldDestroy(w); }
void Physics::Deleter::operator()(dxSpace* s) const { dSpaceDestroy(s); }
void Physics::Deleter::operator()(dxJointGroup* g) const { dJointGroupDestroy(g); }
void Physics::Deleter::operator()(dxGeom* g) const { dGeomDestroy(g); }

Physics::Physics(const DroneParams& params, Vec2 start, double yaw_rad, bool on_ground,
                 double altitude_m, unsigned long seed)
    : params_(params), altitude_m_(altitude_m) {
  init_ode_once();
  dRandSetSeed(seed);
  world_.reset(dWorldCreate());
  dWorldSetGravity(world_.get(), 0, 0, -9.81);
  dWorldSetERP(world_.get(), 0.2);
  dWorldSetCFM(world_.get(), 1e-6);
  dWorldSetContactSurfaceLayer(world_.get(), 0.0005);
  dWorldSetQuickStepNumIterations(world_.get(), 30);
  statics_.reset(dSimpleSpaceCreate(nullptr));
  dSpaceSetCleanup(statics_.get(), 1);  // the space destroys its geoms
  contacts_.reset(dJointGroupCreate(0));
  floor_ = dCreatePlane(statics_.get(), 0, 0, 1, 0);

  body_ = dBodyCreate(world_.get());
  dMass m;
  dMassSetParameters(&m, params.mass_kg, 0, 0, 0, params.inertia_kgm2.x, params.inertia_kgm2.y,
                     params.inertia_kgm2.z, 0, 0, 0);
  dBodySetMass(body_, &m);
  const double z = on_ground ? params.size_m.z / 2 : altitude_m;
  dBodySetPosition(body_, start.x, start.y, z);
  dMatrix3 R;
  dRFromAxisAndAngle(R, 0, 0, 1, yaw_rad);
  dBodySetRotation(body_, R);
  hull_.reset(dCreateBox(nullptr, params.size_m.x, params.size_m.y, params.size_m.z));
  dGeomSetBody(hull_.get(), body_);
  read_state();
}

Physics::~Physics() {
  hull_.reset();  // before the world that owns the body
}

void Physics::add_wall(const Box& box) {
  dGeomID g = dCreateBox(statics_.get(), box.size.x, box.size.y, box.size.z);
  dGeomSetPosition(g, box.centre.x, box.centre.y, box.centre.z);
}

void Physics::near_callback(void* data, dxGeom* a, dxGeom* b) {
  auto* self = static_cast<Physics*>(data);
  dContact contact[max_contacts];
  const int n = dCollide(a, b, max_contacts, &contact[0].geom, sizeof(dContact));
  if (n == 0) return;
  const bool wall = a != self->floor_ && b != self->floor_;
  self->touching_wall_ = self->touching_wall_ || wall;
  for (int i = 0; i < n; ++i) {
    contact[i].surface.mode = dContactBounce | dContactSoftERP | dContactSoftCFM;
    contact[i].surface.mu = wall ? 0.05 : 1.0;  // the hull guard slides along walls
    contact[i].surface.bounce = wall ? 0.2 : 0.05;
    contact[i].surface.bounce_vel = 0.05;
    contact[i].surface.soft_erp = 0.8;
    contact[i].surface.soft_cfm = 1e-6;
    dJointID j = dJointCreateContact(self->world_.get(), self->contacts_.get(), &contact[i]);
    dJointAttach(j, dGeomGetBody(a), dGeomGetBody(b));
  }
}

void Physics::step(const Command& command, double dt_s) {
  const ControlOutput u = control(params_, state_, command, altitude_m_, dt_s, memory_);
  dBodyAddRelForce(body_, 0, 0, u.thrust_n);
  dBodyAddRelTorque(body_, u.torque_nm.x, u.torque_nm.y, u.torque_nm.z);
  const Vec3& v = state_.velocity_mps;
  dBodyAddForce(body_, -params_.drag_ns_per_m * v.x, -params_.drag_ns_per_m * v.y,
                -params_.drag_ns_per_m * v.z);

  touching_wall_ = false;
  dSpaceCollide2(reinterpret_cast<dGeomID>(statics_.get()), hull_.get(), this, &near_callback);
  dWorldQuickStep(world_.get(),
                  dt_s);  // iterative: robust to the redundant contacts of overlapping walls
  dJointGroupEmpty(contacts_.get());
  read_state();
}

void Physics::read_state() {
  const dReal* p = dBodyGetPosition(body_);
  const dReal* v = dBodyGetLinearVel(body_);
  const dReal* w = dBodyGetAngularVel(body_);
  const dReal* R = dBodyGetRotation(body_);  // 3x4, row-major
  state_.position_m = {p[0], p[1], p[2]};
  state_.velocity_mps = {v[0], v[1], v[2]};
  state_.angular_velocity_rps = {w[0], w[1], w[2]};
  state_.rotation = {R[0], R[1], R[2], R[4], R[5], R[6], R[8], R[9], R[10]};
}

}  // namespace crowddrone::sim
