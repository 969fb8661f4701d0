// What a scenario kind means, in one place per kind.
//
// A kind (the "kind" of a scenario file: "figure-of-eight",
// "dynamic-blocked-path") is one file, sim/kinds/NAME.cpp, that defines
// `const ScenarioRules& kinds::NAME()`: how its fields load from the JSON, its
// events at every step (ring passed, wall spawned, goal), what ends a run, the
// optimal member's pursuit target, the distance to the target, the optimal
// path, which metrics apply, what the report shows as completion, the map's
// scale, and what the camera and the top-down map draw for it. The arena, the
// bots, the metrics, the renderers, the evaluation, the report and the live
// server ask these rules and never test a kind themselves. sim/CMakeLists.txt
// finds the files under sim/kinds/ and registers them (sim/kinds/registry.cpp.in).
//
// The rules are constant and stateless: the constant data is in Scenario, the
// mutable state in Progress, so one object serves every scenario of its kind.
#pragma once

#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "sim/palette.hpp"
#include "sim/run_records.hpp"
#include "sim/scenario.hpp"

namespace crowddrone::sim {

class ScenarioReader;  // sim/scenario_reader.hpp
struct Metrics;        // sim/metrics.hpp

/// What a kind's rules may do to the run during a step.
class StepEffects {
 public:
  /// Records an event at the step's time.
  virtual void emit(EventKind kind, int index, std::string data) = 0;
  /// A wall the drone collides with from now on (the rules also keep it in Progress::walls).
  virtual void add_wall(const Box& wall) = 0;
  /// The run's seeded coin (seeded from ArenaConfig::seed): 0 or 1, a new toss at each call.
  virtual int toss() = 0;

 protected:
  ~StepEffects() = default;
};

/// What a kind adds to the room for the onboard camera and the top-down map.
/// Both always draw the room, its four walls, the floor grid, the walls in
/// Progress::walls and (the map) the optimal path, the trail and the drone.
struct SceneItems {
  /// A ring flown through: a torus on camera; on the map a bar across its
  /// direction of flight with its label.
  struct Hoop {
    Vec3 centre;
    double yaw_rad = 0;  ///< as Ring::yaw_rad
    double radius_m = 0, tube_m = 0;
    int label = 0;
    bool lit = false;  ///< the next one
  };
  /// An area marked on the floor: on the map always (filled, labelled when the
  /// label is not empty); on camera as a thin slab when `on_camera`.
  struct Area {
    Rect rect;
    palette::Rgb colour{};
    std::string label;
    bool on_camera = true;
  };
  /// A solid marker standing in the room, drawn by the camera only.
  struct Post {
    Box box;
    palette::Rgb colour{};
  };
  std::vector<Area> areas;  ///< drawn first, under the path (map) and in this order
  std::vector<Post> posts;
  std::vector<Hoop> hoops;  ///< drawn last
};

class ScenarioRules {
 public:
  /// The kind's name as scenario files write it.
  virtual std::string_view kind() const = 0;

  // Loading.
  /// Reads the kind's fields of `r.root()` into `s`, including the interior and
  /// the walls' height; the common fields (name, kind, drone_start,
  /// flight_altitude) are read already. Throws ScenarioError through `r`.
  virtual void load(const ScenarioReader& r, Scenario& s) const = 0;

  // The run.
  /// The progress at the start of a run from the scenario's start pose.
  virtual void start(const Scenario& s, Progress& p) const = 0;
  /// The kind's events of one step in which the drone moved from `before` to
  /// `after` (arena steps and, for redrawing, the samples of a stored trail).
  virtual void step(const Scenario& s, Progress& p, Vec3 before, Vec3 after,
                    StepEffects& effects) const = 0;
  /// Whether the run is over (the arena stops stepping a headless run).
  virtual bool finished(const Scenario& s, const Progress& p) const = 0;

  // Where to go.
  /// The optimal member's pure-pursuit target for a drone at `drone`.
  virtual Vec2 pursuit_target(const Scenario& s, const Progress& p, Vec2 drone,
                              double lookahead_m) const = 0;
  /// Where a member who keeps to one side of an obstacle that has appeared
  /// heads instead of the way through (`left`: the left of the course's
  /// direction), while there is one ahead; nothing for kinds without such
  /// obstacles (the crowd model's wall_side_habit, crowd_model.hpp).
  virtual std::optional<Vec2> side_target(const Scenario& /*s*/, const Progress& /*p*/,
                                          Vec2 /*drone*/, bool /*left*/,
                                          double /*lookahead_m*/) const {
    return std::nullopt;
  }
  /// Distance from the drone to what it should reach next (ring, goal).
  virtual double distance_to_target_m(const Scenario& s, const Progress& p, Vec2 drone) const = 0;
  /// The id of the ring to fly through next, for kinds that have one.
  virtual std::optional<int> next_ring_id(const Scenario& s, const Progress& p) const = 0;
  /// The optimal path for the positional error and the map.
  virtual std::vector<Vec2> optimal_path(const Scenario& s) const = 0;
  virtual bool optimal_path_closed() const = 0;

  // Evaluation and report.
  /// Whether a metric of kind_metric_keys (metrics.hpp) applies to this kind
  /// (the other metrics apply to every kind).
  virtual bool metric_applies(std::string_view key) const = 0;
  /// The report's "completed" cell for a group of runs: "57 rings", "3/5".
  virtual std::string completion(std::span<const Metrics> runs) const = 0;
  /// The share of runs that completed the scenario, for kinds a run can complete.
  virtual std::optional<double> completion_share(std::span<const Metrics> runs) const = 0;
  /// Metric keys the report plots against the malicious fraction of a sweep.
  virtual std::span<const std::string_view> sweep_metrics() const = 0;
  /// Pixels per metre of the report's top-down map.
  virtual double map_px_per_m() const = 0;

  // Drawing.
  /// Appends what the camera and the map draw for this kind to `out`.
  virtual void scene(const Scenario& s, const Progress& p, SceneItems& out) const = 0;

 protected:
  ~ScenarioRules() = default;
};

/// `v` rounded to the millimetre, as the events' JSON data holds coordinates.
double event_number(double v);

/// Every registered kind, in the order of their file names.
std::span<const ScenarioRules* const> scenario_kinds();

/// The rules of `kind`. Throws ScenarioError naming the valid kinds.
const ScenarioRules& rules_for(std::string_view kind);

/// For the live state message: the id of the ring to fly through next, or
/// nothing when the scenario's kind has no rings to follow.
std::optional<int> next_ring_id(const Scenario& s, const Progress& p);

/// What the live state message says about a run's progress, for every kind.
struct ProgressSummary {
  int rings_passed = 0;
  std::optional<int> next_ring_id;  ///< kinds with rings to follow only
  int walls_spawned = 0;            ///< triggers that have fired
  int collisions = 0;
  bool finished = false;  ///< the kind's end (ScenarioRules::finished)
};
ProgressSummary summarize(const Scenario& s, const Progress& p);

}  // namespace crowddrone::sim
