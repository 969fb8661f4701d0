// The store's throughput: rows a second through the writer thread into a real
// file, from 1 and 4 producer threads, timed until flush() returns (DESIGN.md:
// >= 200,000 rows/s sustained). The mix is a live run's: mostly trajectory
// samples, votes and decisions, a few weights and events.
#include <benchmark/benchmark.h>
#include <unistd.h>

#include <filesystem>
#include <string>
#include <thread>
#include <vector>

#include "server/store/store.hpp"

using namespace crowddrone;
using namespace crowddrone::server;
namespace fs = std::filesystem;

namespace {

constexpr int rows_per_producer = 200'000;

/// Row i of a producer's stream: 50% samples, 30% votes, 15% decisions,
/// 4% weights, 1% events.
void produce(Store& store, std::int64_t run, int producer, int count) {
  sim::Sample s;
  for (int i = 0; i < count; ++i) {
    const double t = i * 0.001;
    const int k = i % 100;
    if (k < 50) {
      s.t_s = t;
      s.position_m = {t, -t, 1.3};
      s.yaw_rad = 0.01 * k;
      store.sample(run, s);
    } else if (k < 80) {
      store.vote(run, t, producer * 1000 + k, static_cast<agg::Action>(k % 4), k != 79,
                 k == 79 ? "rate_limited" : "");
    } else if (k < 95) {
      store.decision(run, t, {1, k % 3 - 1});
    } else if (k < 99) {
      store.weight(run, t, k, 0.5, k == 95);
    } else {
      store.event(run, {t, sim::EventKind::ring_passed, i, "{}"});
    }
  }
}

void BM_StoreRows(benchmark::State& state) {
  const int producers = static_cast<int>(state.range(0));
  const fs::path dir =
      fs::temp_directory_path() / ("crowddrone-store-bench-" + std::to_string(::getpid()));
  std::int64_t rows = 0;
  for (auto _ : state) {
    state.PauseTiming();
    fs::remove_all(dir);
    fs::create_directories(dir);
    auto store = std::make_unique<Store>(dir / "bench.db");
    const std::int64_t run = store->begin_run({"bench", "mob", "{}", 1, "live"});
    state.ResumeTiming();
    std::vector<std::thread> threads;
    threads.reserve(static_cast<std::size_t>(producers));
    for (int p = 0; p < producers; ++p)
      threads.emplace_back([&, p] { produce(*store, run, p, rows_per_producer / producers); });
    for (auto& t : threads) t.join();
    if (!store->flush()) state.SkipWithError(store->stats().last_error.c_str());
    state.PauseTiming();
    const StoreStats st = store->close();
    rows += static_cast<std::int64_t>(st.rows_written);
    state.counters["commits"] = static_cast<double>(st.commits);
    store.reset();
    state.ResumeTiming();
  }
  fs::remove_all(dir);
  state.SetItemsProcessed(rows);
}
BENCHMARK(BM_StoreRows)->Arg(1)->Arg(4)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
