// The dynamic blocked path's section rule, for tests and tools that place
// its walls by hand (everything else about the kind is in its .cpp).
#pragma once

#include <vector>

#include "sim/scenario.hpp"

namespace crowddrone::sim {

/// The wall sections that appear at trigger `t` when the drone is at `drone_y`:
/// the two nearest always, plus one of the other two chosen by `coin` (0 or 1).
std::vector<Box> wall_sections(const Scenario& s, const Trigger& t, double drone_y, int coin);

}  // namespace crowddrone::sim
