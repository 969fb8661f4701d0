// Render + JPEG encode per onboard frame, median and p99, at 640x480 and
// 1280x720. Target: <= 7 ms median at 640x480 on one core. llvmpipe reads
// LP_NUM_THREADS when the context is made, so compare settings by hand:
//   LP_NUM_THREADS=0 taskset -c 1 build/release/bench/render_bench
//   LP_NUM_THREADS=1 taskset -c 1 build/release/bench/render_bench
//   LP_NUM_THREADS=2 build/release/bench/render_bench
#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <vector>

#include "sim/jpeg.hpp"
#include "sim/render.hpp"

using namespace crowddrone::sim;

namespace {

void BM_frame(benchmark::State& state, const char* scenario) {
  const Scenario s = find_scenario(scenario, CROWDDRONE_CONFIG_DIR);
  auto renderer =
      make_renderer({static_cast<int>(state.range(0)), static_cast<int>(state.range(1)), 90});
  JpegEncoder jpeg(80);
  Image image;
  Progress progress;
  progress.next_ring = 1;
  std::vector<double> ms;
  std::size_t bytes = 0;
  double yaw = 0;
  for (auto _ : state) {
    const auto t0 = std::chrono::steady_clock::now();
    // A moving camera, so no frame repeats the last one.
    renderer->render(s, progress, onboard_camera({0.5 * std::cos(yaw), -2, 1.3}, yaw), image);
    bytes = jpeg.encode(image).size();
    const auto t1 = std::chrono::steady_clock::now();
    ms.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
    state.SetIterationTime(std::chrono::duration<double>(t1 - t0).count());
    yaw += 0.05;
  }
  std::sort(ms.begin(), ms.end());
  state.counters["median_ms"] = ms[ms.size() / 2];
  state.counters["p99_ms"] = ms[std::min(ms.size() - 1, ms.size() * 99 / 100)];
  state.counters["jpeg_kB"] = static_cast<double>(bytes) / 1000.0;
}

}  // namespace

BENCHMARK_CAPTURE(BM_frame, foe, "figure-of-eight")
    ->Args({640, 480})
    ->Args({1280, 720})
    ->UseManualTime()
    ->Unit(benchmark::kMillisecond)
    ->MinTime(3.0);
BENCHMARK_CAPTURE(BM_frame, dbp, "dynamic-blocked-path")
    ->Args({640, 480})
    ->UseManualTime()
    ->Unit(benchmark::kMillisecond)
    ->MinTime(3.0);

BENCHMARK_MAIN();
