#include "tests/aggregators/streams.hpp"

#include <algorithm>
#include <cmath>

namespace crowddrone::ref {

Stream random_stream(std::uint64_t seed, std::size_t max_events) {
  std::mt19937_64 rng(seed);
  auto uniform = [&](double lo, double hi) {
    return std::uniform_real_distribution<>(lo, hi)(rng);
  };
  auto chance = [&](double p) { return uniform(0, 1) < p; };
  auto pick = [&](int lo, int hi) { return std::uniform_int_distribution<>(lo, hi)(rng); };

  Stream s;
  const double windows[] = {2.0, 2.0, 0.5, 1.0, 0.3, 1.7};
  const double alphas[] = {0.94, 0.94, 0.5, 0.0, 1.0, 0.8};
  const double w0s[] = {0.5, 0.5, 0.0, 1.0, 0.25};
  s.params.window_s = windows[pick(0, 5)];
  s.params.alpha = alphas[pick(0, 5)];
  s.params.w0 = w0s[pick(0, 4)];

  const int size_class = pick(0, 2);
  s.crowd = size_class == 0 ? pick(1, 10) : size_class == 1 ? pick(11, 50) : pick(51, 200);
  const double duration = uniform(0.5, 20.0);
  // Quantised clocks make many equal timestamps, including exactly on T_i = i * d.
  const double grid = chance(0.3) ? (chance(0.5) ? s.params.window_s / 4 : 0.1) : 0.0;
  const bool unknown_actions_skewed = chance(0.5);

  std::vector<StreamEvent> ev;
  for (int m = 0; m < s.crowd; ++m) {
    if (chance(0.1)) continue;  // silent member
    const double join = chance(0.3) ? uniform(0, duration) : 0.0;
    const double mean_interval = std::exp(uniform(std::log(0.05), std::log(3.0)));
    const double leave_at = chance(0.1) ? uniform(join, duration) : 1e300;
    const double back_at = chance(0.5) ? leave_at + uniform(0, 4) : 1e300;
    bool left = false;
    // A member's favourite action, so that crowds agree more than chance.
    const auto favourite = static_cast<agg::Action>(pick(0, 3));
    for (double t = join + uniform(0, mean_interval); t < duration;
         t += std::exponential_distribution<>(1.0 / mean_interval)(rng)) {
      if (!left && t >= leave_at) {
        ev.push_back({leave_at, static_cast<agg::MemberId>(m), agg::Action::forward, true});
        left = true;
      }
      if (left && t < back_at) continue;
      left = false;
      const int burst = chance(0.05) ? pick(2, 6) : 1;  // key mashing, same timestamp
      for (int b = 0; b < burst; ++b) {
        agg::Action a = unknown_actions_skewed && chance(0.6)
                            ? favourite
                            : static_cast<agg::Action>(pick(0, 3));
        ev.push_back({t, static_cast<agg::MemberId>(m), a, false});
      }
    }
  }
  if (grid > 0)
    for (StreamEvent& e : ev) e.t_s = std::floor(e.t_s / grid) * grid;
  // Arrival order: by time; equal times keep the order generated (stable).
  std::stable_sort(ev.begin(), ev.end(),
                   [](const StreamEvent& a, const StreamEvent& b) { return a.t_s < b.t_s; });
  if (ev.size() > max_events) ev.resize(max_events);
  s.events = std::move(ev);
  return s;
}

}  // namespace crowddrone::ref
