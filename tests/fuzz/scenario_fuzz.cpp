// The scenario loader (sim/scenario.hpp): load_scenario on the input written
// to a file of this process's own under /tmp; then a scenario that loaded is
// flown for a few hundred steps by its own rules (the pursuit target, the
// kind's step, scene and summary), as the arena and the bots would.
//
// Checked: ScenarioError, naming the file, is the only way the loader
// refuses; a loaded scenario names a registered kind, starts inside its
// interior below its walls, and its rules keep their indices in range
// (the next ring is on the path, a passed ring is one of the scenario's,
// one fired flag per trigger).
#include <unistd.h>

#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>

#include "sim/scenario.hpp"
#include "sim/scenario_rules.hpp"
#include "tests/fuzz/check.hpp"

namespace sim = crowddrone::sim;

namespace {

std::filesystem::path file;

class Effects final : public sim::StepEffects {
 public:
  explicit Effects(const sim::Scenario& s) : s_(s) {}
  void emit(sim::EventKind kind, int index, std::string /*data*/) override {
    if (kind == sim::EventKind::ring_passed) {
      bool known = false;
      for (const sim::Ring& r : s_.rings) known = known || r.id == index;
      FUZZ_CHECK(known, "step: a ring passed that the scenario does not have");
    }
    if (kind == sim::EventKind::wall_spawned)
      FUZZ_CHECK(index >= 0 && static_cast<std::size_t>(index) < s_.triggers.size(),
                 "step: a wall of a trigger the scenario does not have");
  }
  void add_wall(const sim::Box& /*wall*/) override {}
  int toss() override { return coin_ ^= 1; }

 private:
  const sim::Scenario& s_;
  int coin_ = 0;
};

void fly(const sim::Scenario& s) {
  const sim::ScenarioRules& rules = s.rules();
  FUZZ_CHECK(rules.kind() == s.kind, "a scenario whose rules are another kind's");
  FUZZ_CHECK(s.interior.contains(s.start), "a start outside the interior");
  FUZZ_CHECK(s.altitude_m < s.wall_height_m, "an altitude not below the walls");
  sim::Progress p;
  rules.start(s, p);
  Effects effects(s);
  sim::Vec3 at{s.start.x, s.start.y, s.altitude_m};
  for (int i = 0; i < 400 && !rules.finished(s, p); ++i) {
    if (!s.path.empty()) FUZZ_CHECK(p.next_ring < s.path.size(), "the next ring is off the path");
    const sim::Vec2 target = rules.pursuit_target(s, p, at.xy(), 1.0);
    (void)rules.distance_to_target_m(s, p, at.xy());
    (void)sim::summarize(s, p);
    // Half a metre towards the target, as a drone at 1 m/s does in half a second.
    const sim::Vec2 d = target - at.xy();
    const double n = sim::norm(d);
    const double k = n > 0.5 ? 0.5 / n : 1.0;
    const sim::Vec3 next{at.x + k * d.x, at.y + k * d.y, at.z};
    rules.step(s, p, at, next, effects);
    at = next;
  }
  FUZZ_CHECK(p.fired.empty() || p.fired.size() == s.triggers.size(), "a flag per trigger");
  sim::SceneItems items;
  rules.scene(s, p, items);
  (void)s.optimal_path();
  (void)s.boundary_walls();
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  file = std::filesystem::temp_directory_path() /
         ("crowddrone-fuzz-scenario-" + std::to_string(::getpid()) + ".json");
  std::atexit([] {
    std::error_code ec;
    std::filesystem::remove(file, ec);
  });
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  {
    std::ofstream out(file, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  }
  sim::Scenario s;
  try {
    s = sim::load_scenario(file);
  } catch (const sim::ScenarioError& e) {
    FUZZ_CHECK(std::string_view(e.what()).starts_with(file.string() + ": "),
               "load_scenario: an error that does not name the file");
    return 0;
  }
  fly(s);
  return 0;
}
