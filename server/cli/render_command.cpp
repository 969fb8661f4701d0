// `crowddrone render`: one onboard frame or a top-down map, to a JPEG or PNG.
#include <fstream>
#include <iostream>
#include <sstream>

#include "server/cli/cli.hpp"
#include "sim/arena.hpp"
#include "sim/jpeg.hpp"
#include "sim/render.hpp"
#include "sim/scenario_rules.hpp"
#include "sim/top_down.hpp"

namespace crowddrone::server {

namespace {

constexpr OptionSpec render_options[] = {
    {"scenario", "S", "a scenario name (config/scenarios/S.json) or file (required)"},
    {"pose", "X,Y,Z,YAW", "the drone's pose (default: the scenario's start, at flight altitude)"},
    {"top-down", "", "draw the top-down map instead of the onboard camera"},
    {"trajectory", "FILE.csv",
     "a trajectory from `simulate --trajectory`: the trail, and the "
     "drone at its last sample"},
    {"out", "FILE", "FILE.jpg, FILE.jpeg or FILE.png (required)"},
    {"width", "PX", "camera width (default 640)"},
    {"height", "PX", "camera height (default 480)"},
    {"fov", "DEG", "horizontal field of view (default 90)"},
    {"quality", "Q", "JPEG quality 1..100 (default 80)"},
    {"next-ring", "ID", "scenarios with rings: the ring shown lit (default: the first ahead)"},
    {"walls", "N",
     "scenarios with triggers: show the walls of the first N triggers (default: "
     "those the trajectory fired, or none)"},
    {"seed", "N", "the run's seed, which picks each wall's third section (default 1)"},
    {"config-dir", "DIR", "where scenarios/*.json are"},
    {"help", "", "this text"},
};

struct Pose {
  sim::Vec3 position;
  double yaw = 0;
};

Pose parse_pose(const std::string& text) {
  std::stringstream in(text);
  double v[4];
  char comma = 0;
  for (int i = 0; i < 4; ++i) {
    if (!(in >> v[i]) || !std::isfinite(v[i]) || (i < 3 && !(in >> comma && comma == ',')))
      throw UsageError("bad pose '" + text + "' (expected x,y,z,yaw, e.g. 0,-2,1.3,1.57)");
  }
  if (!in.eof() && in.peek() != EOF) throw UsageError("bad pose '" + text + "'");
  return {{v[0], v[1], v[2]}, v[3]};
}

// Reads the x, y and yaw columns of a trajectory CSV; throws std::runtime_error.
std::vector<sim::Sample> read_trajectory(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open the trajectory");
  std::string line;
  if (!std::getline(in, line) || line.rfind("t,x,y,z,yaw", 0) != 0)
    throw std::runtime_error(path + ": expected a header starting t,x,y,z,yaw");
  std::vector<sim::Sample> out;
  std::size_t n = 1;
  while (std::getline(in, line)) {
    ++n;
    if (line.empty()) continue;
    std::stringstream row(line);
    sim::Sample s;
    char c1 = 0, c2 = 0, c3 = 0, c4 = 0;
    if (!(row >> s.t_s >> c1 >> s.position_m.x >> c2 >> s.position_m.y >> c3 >> s.position_m.z >>
          c4 >> s.yaw_rad) ||
        c1 != ',' || c2 != ',' || c3 != ',' || c4 != ',')
      throw std::runtime_error(path + ": line " + std::to_string(n) + ": expected numbers");
    out.push_back(s);
  }
  return out;
}

}  // namespace

int render_command(std::span<const std::string> args) {
  const Options opts(args, render_options);
  if (opts.has("help")) {
    std::cout << "Usage: crowddrone render --scenario S [--pose x,y,z,yaw] [--top-down]\n"
                 "                         [--trajectory FILE.csv] --out FILE\n"
                 "Draws the drone's onboard camera, or the top-down map, to a JPEG or PNG.\n\n"
              << describe(render_options);
    return 0;
  }
  const std::string out = opts.required("out");
  sim::CameraSettings camera;
  camera.width = static_cast<int>(opts.number("width", camera.width));
  camera.height = static_cast<int>(opts.number("height", camera.height));
  camera.hfov_deg = opts.number("fov", camera.hfov_deg);
  const double quality = opts.number("quality", 80);
  if (quality < 1 || quality > 100) throw UsageError("option '--quality' must be 1..100");
  const double walls = opts.number("walls", 0);
  if (walls < 0 || walls != std::floor(walls)) throw UsageError("option '--walls' expects N >= 0");

  sim::Scenario s;
  std::vector<sim::Sample> trajectory;
  try {
    s = sim::find_scenario(opts.required("scenario"), config_dir(opts));
    if (auto t = opts.get("trajectory")) trajectory = read_trajectory(*t);
  } catch (const std::exception& e) {
    std::cerr << "crowddrone render: " << e.what() << "\n";
    return 1;
  }
  Pose pose{{s.start.x, s.start.y, s.altitude_m}, s.start_yaw_rad};
  if (!trajectory.empty()) pose = {trajectory.back().position_m, trajectory.back().yaw_rad};
  if (auto p = opts.get("pose")) pose = parse_pose(*p);

  // The progress of a run starting at this pose (the ring ahead, say), by the scenario's rules.
  sim::Progress progress;
  {
    sim::Scenario at_pose = s;
    at_pose.start = pose.position.xy();
    at_pose.start_yaw_rad = pose.yaw;
    s.rules().start(at_pose, progress);
  }
  if (auto id = opts.get("next-ring")) {
    const double want = opts.number("next-ring", 0);
    bool found = false;
    for (std::size_t i = 0; i < s.path.size() && !found; ++i)
      if (s.rings[static_cast<std::size_t>(s.path[i])].id == want) {
        progress.next_ring = i;
        found = true;
      }
    if (!found) throw UsageError("no ring has id " + *id);
  }
  const auto seed = static_cast<std::uint64_t>(opts.number("seed", 1));
  std::vector<sim::Vec2> trail;
  trail.reserve(trajectory.size());
  for (const sim::Sample& x : trajectory) trail.push_back(x.position_m.xy());
  if (opts.has("walls") || trail.empty()) {
    // The first N triggers fired from the pose, in order.
    std::vector<sim::Vec2> walk;
    for (std::size_t i = 0; i < s.triggers.size() && i < static_cast<std::size_t>(walls); ++i)
      walk.push_back({s.triggers[i].x0_m, pose.position.y});
    progress.walls = sim::walls_along(s, walk, seed);
  } else {
    progress.walls = sim::walls_along(s, trail, seed);
  }

  sim::Image image;
  try {
    if (opts.has("top-down")) {
      const sim::TopDownMap map(s, 40);
      map.draw(progress, trail, sim::TopDownMap::DronePose{pose.position.xy(), pose.yaw}, image);
    } else {
      auto renderer = sim::make_renderer(camera);
      renderer->render(s, progress, sim::onboard_camera(pose.position, pose.yaw), image);
    }
    sim::write_image(out, image, static_cast<int>(quality));
  } catch (const std::exception& e) {
    std::cerr << "crowddrone render: " << e.what() << "\n";
    return 1;
  }
  std::cerr << "render: wrote " << out << " (" << image.width << "x" << image.height << ")\n";
  return 0;
}

}  // namespace crowddrone::server
