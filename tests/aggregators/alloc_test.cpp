// DESIGN.md: no allocation per vote in steady state. This binary counts every
// operator new; after a warm-up that lets the windows grow to the crowd's rate,
// a further minute of votes must allocate nothing.
#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <new>
#include <random>

#include "aggregators/aggregator.hpp"

namespace {
std::atomic<long> allocations{0};
}

void* operator new(std::size_t n) {
  allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(n == 0 ? 1 : n)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }

namespace {
struct Null final : crowddrone::agg::DecisionSink {
  long decisions = 0;
  void decide(double, crowddrone::agg::Decision) override { ++decisions; }
};
}  // namespace

int main() {
  using namespace crowddrone::agg;
  int passed = 0, failed = 0;
  for (std::string_view name : aggregator_names()) {
    auto agg = make_aggregator(name);
    Null sink;
    std::mt19937 rng(3);
    const int crowd = 500;
    double t = 0;
    auto run_for = [&](double seconds) {
      const double end = t + seconds;
      while (t < end) {
        t += 1.5 / crowd * std::uniform_real_distribution<>(0.5, 1.5)(rng);
        agg->vote(t, static_cast<MemberId>(rng() % crowd), static_cast<Action>(rng() % 4), sink);
      }
    };
    run_for(60);  // warm-up: every member seen, buffers at their size
    const long before = allocations.load();
    run_for(60);
    const long during = allocations.load() - before;
    const bool ok = during == 0 && sink.decisions > 0;
    std::printf("%-16s %ld allocations in 60 s of votes (%ld decisions): %s\n",
                std::string(name).c_str(), during, sink.decisions, ok ? "ok" : "FAILED");
    (ok ? passed : failed) += 1;
  }
  std::printf("%d passed, %d failed\n", passed, failed);
  return failed == 0 ? 0 : 1;
}
