// The constant description of a scenario: the room or corridor and the
// drone's start (every kind), and what a kind places in it: rings and the path
// through them (figure of eight), triggers, wall sections and a goal (dynamic
// blocked path). Loaded once from config/scenarios/*.json and never changed
// during a run; the mutable state is Progress (the arena owns it).
//
// What a kind means (its fields, its events, what ends a run, targets,
// metrics, drawing) is its ScenarioRules, one file per kind under sim/kinds/
// (sim/scenario_rules.hpp); the rest of the code asks the rules.
#pragma once

#include <filesystem>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "sim/geometry.hpp"

namespace crowddrone::sim {

class ScenarioRules;

/// A scenario file that cannot be read or used: names the file and the field.
struct ScenarioError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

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
  std::string kind;  ///< the file's "kind", which names its rules (rules_for)
  Rect interior;     ///< where the drone may fly; walls surround it
  double wall_height_m = 3.0;
  Vec2 start;
  double start_yaw_rad = 0;
  bool start_on_ground = true;
  double altitude_m = 1.3;  ///< flight altitude held by the controller

  // Rings flown through in order (figure of eight).
  double ring_radius_m = 0.75;
  double ring_tube_m = 0.02;
  std::vector<Ring> rings;
  std::vector<int> path;  ///< indices into rings, in flying order

  // Triggers, wall sections and a goal (dynamic blocked path).
  Vec2 goal;
  Rect goal_region;
  std::vector<Trigger> triggers;
  std::vector<double> section_centres_y;
  Vec3 section_size;  ///< x, y, z extent of one wall section

  /// The rules of `kind`. Throws ScenarioError for a kind no file under sim/kinds/ defines.
  const ScenarioRules& rules() const;

  /// The optimal path for the positional error and the map (the kind's rule).
  std::vector<Vec2> optimal_path() const;
  bool optimal_path_closed() const;

  /// The four walls around the interior, as boxes `thickness` thick, in the
  /// order -x, +x, -y, +y (each drawn in its own colour).
  std::vector<Box> boundary_walls(double thickness_m = 0.5) const;
};

/// The scenario's mutable state during a run.
struct Progress {
  std::size_t next_ring = 0;  ///< index into Scenario::path of the ring to fly through next
  int rings_passed = 0;
  std::vector<bool> fired;  ///< per trigger
  std::vector<Box> walls;   ///< wall sections that have appeared (they collide)
  bool goal_reached = false;
  int collisions = 0;
};

/// Reads a scenario file. Throws ScenarioError naming the file and the field.
Scenario load_scenario(const std::filesystem::path& file);

/// A scenario by name (config/scenarios/NAME.json under `config_dir`) or by path.
Scenario find_scenario(const std::string& name_or_path, const std::filesystem::path& config_dir);

/// The names of the scenarios under `config_dir`/scenarios (NAME.json), sorted.
std::vector<std::string> scenario_names(const std::filesystem::path& config_dir);

}  // namespace crowddrone::sim
