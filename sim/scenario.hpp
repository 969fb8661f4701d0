// The constant description of a scenario: the room or corridor, the rings and
// their path (figure of eight), the triggers, wall sections and goal (dynamic
// blocked path). Loaded once from config/scenarios/*.json and never changed
// during a run (the mutable state lives in the arena).
#pragma once

#include <filesystem>
#include <stdexcept>
#include <string>
#include <vector>

#include "sim/geometry.hpp"

namespace crowddrone::sim {

/// A scenario file that cannot be read or used: names the file and the field.
struct ScenarioError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

enum class ScenarioKind { figure_of_eight, dynamic_blocked_path };

struct Ring {
  int id = 0;
  Vec3 centre;
  double yaw_rad = 0;  ///< the hoop's normal (direction of flight) is (-sin yaw, cos yaw, 0)
  Vec2 normal() const { return {-std::sin(yaw_rad), std::cos(yaw_rad)}; }
};

struct Trigger {
  double x0_m = 0, x1_m = 0;  ///< the band the drone enters (any y)
  double spawn_x_m = 0;       ///< where the wall appears
};

struct Scenario {
  std::string name;
  ScenarioKind kind = ScenarioKind::figure_of_eight;
  Rect interior;  ///< where the drone may fly; walls surround it
  double wall_height_m = 3.0;
  Vec2 start;
  double start_yaw_rad = 0;
  bool start_on_ground = true;
  double altitude_m = 1.3;  ///< flight altitude held by the controller

  // Figure of eight.
  double ring_radius_m = 0.75;
  double ring_tube_m = 0.02;
  std::vector<Ring> rings;
  std::vector<int> path;  ///< indices into rings, a closed loop

  // Dynamic blocked path.
  Vec2 goal;
  Rect goal_region;
  std::vector<Trigger> triggers;
  std::vector<double> section_centres_y;
  Vec3 section_size;  ///< x, y, z extent of one wall section

  /// The optimal path for the positional error: ring centres in path order,
  /// closed (figure of eight); start to goal (dynamic blocked path).
  std::vector<Vec2> optimal_path() const;
  bool optimal_path_closed() const { return kind == ScenarioKind::figure_of_eight; }

  /// The four walls around the interior, as boxes `thickness` thick, in the
  /// order -x, +x, -y, +y (each drawn in its own colour).
  std::vector<Box> boundary_walls(double thickness_m = 0.5) const;

  /// The wall sections that appear at trigger `t` when the drone is at `y`:
  /// the two nearest always, plus one of the other two chosen by `coin` (0 or 1).
  std::vector<Box> wall_sections(const Trigger& t, double drone_y, int coin) const;
};

/// Reads a scenario file. Throws ScenarioError naming the file and the field.
Scenario load_scenario(const std::filesystem::path& file);

/// A scenario by name (config/scenarios/NAME.json under `config_dir`) or by path.
Scenario find_scenario(const std::string& name_or_path, const std::filesystem::path& config_dir);

}  // namespace crowddrone::sim
