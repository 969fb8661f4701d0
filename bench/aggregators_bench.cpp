// Votes per second of each aggregator against crowd size (issue: cost flat in
// crowd size), and of a naive rescan of all members on every vote.
//
// Every member votes about every 1.5 s (the paper's 40 votes per minute), so a
// crowd of N produces N / 1.5 votes per second of run time and the 2 s window
// holds about 1.33 N votes. Run by hand:
//   build/release/bench/aggregators_bench --benchmark_min_time=0.5
#include <benchmark/benchmark.h>

#include <array>
#include <random>
#include <vector>

#include "aggregators/aggregator.hpp"
#include "aggregators/borda.hpp"
#include "aggregators/majority.hpp"

using namespace crowddrone::agg;

namespace {

struct Vote {
  double t_s;
  MemberId member;
  Action action;
};

// One pass of votes from `crowd` members; the caller repeats it with a time offset.
struct Timeline {
  std::vector<Vote> votes;
  double duration_s = 0;
};

Timeline make_timeline(int crowd) {
  std::mt19937 rng(42);
  Timeline tl;
  const std::size_t n = std::max<std::size_t>(1 << 16, static_cast<std::size_t>(crowd) * 8);
  const double spacing = 1.5 / crowd;  // mean time between two votes of the crowd
  double t = 0;
  for (std::size_t i = 0; i < n; ++i) {
    t += spacing * std::uniform_real_distribution<>(0.5, 1.5)(rng);
    // 60% of members favour forward, so that tallies are not uniform.
    Action a = rng() % 10 < 6 ? Action::forward : static_cast<Action>(rng() % 4);
    tl.votes.push_back({t, static_cast<MemberId>(rng() % crowd), a});
  }
  tl.duration_s = t + spacing;
  return tl;
}

struct Null final : DecisionSink {
  Decision last{};
  void decide(double, Decision d) override { last = d; }
};

// Feeds the timeline round and round; the first full pass is a warm-up.
template <class F>
void feed(benchmark::State& state, const Timeline& tl, F&& vote) {
  for (const Vote& v : tl.votes) vote(v.t_s, v.member, v.action);
  double offset = tl.duration_s;
  std::size_t i = 0;
  for (auto _ : state) {
    const Vote& v = tl.votes[i];
    vote(v.t_s + offset, v.member, v.action);
    if (++i == tl.votes.size()) {
      i = 0;
      offset += tl.duration_s;
    }
  }
  state.SetItemsProcessed(state.iterations());
}

void BM_aggregator(benchmark::State& state, const char* name) {
  const Timeline tl = make_timeline(static_cast<int>(state.range(0)));
  auto agg = make_aggregator(name);
  Null sink;
  feed(state, tl, [&](double t, MemberId m, Action a) { agg->vote(t, m, a, sink); });
  benchmark::DoNotOptimize(sink.last);
}

// The naive alternative: every member's latest vote in an array, and every
// vote rescans all members for the tallies (boundaries rescan them too).
class NaiveRescan {
 public:
  NaiveRescan(int crowd, bool borda)
      : borda_(borda), t_(crowd, -1e300), a_(crowd, Action::forward), w_(crowd, 0.5) {}

  Decision vote(double t, MemberId m, Action a) {
    while (next_ * 2.0 <= t) boundary(next_++ * 2.0);
    t_[m] = t;
    a_[m] = a;
    std::array<double, 4> sums{};
    for (std::size_t u = 0; u < t_.size(); ++u)
      if (t_[u] > t - 2.0) sums[index(a_[u])] += borda_ ? 1.0 : w_[u];
    return borda_ ? borda_winner(sums) : decision_of(majority_winner(sums, a));
  }

 private:
  void boundary(double T) {
    std::array<int, 4> counts{};
    for (std::size_t u = 0; u < t_.size(); ++u)
      if (t_[u] > T - 2.0) counts[index(a_[u])] += 1;
    const int total = counts[0] + counts[1] + counts[2] + counts[3];
    for (std::size_t u = 0; u < t_.size(); ++u)
      if (t_[u] > T - 2.0) w_[u] = 0.94 * w_[u] + 0.06 * counts[index(a_[u])] / total;
  }

  bool borda_;
  std::vector<double> t_;
  std::vector<Action> a_;
  std::vector<double> w_;
  long next_ = 1;
};

void BM_naive(benchmark::State& state, bool borda) {
  const int crowd = static_cast<int>(state.range(0));
  const Timeline tl = make_timeline(crowd);
  NaiveRescan naive(crowd, borda);
  Decision last{};
  feed(state, tl, [&](double t, MemberId m, Action a) { last = naive.vote(t, m, a); });
  benchmark::DoNotOptimize(last);
}

void crowds(benchmark::internal::Benchmark* b) {
  for (int n : {10, 100, 1000, 10000, 100000}) b->Arg(n);
}
// The naive rescan costs ~17 us a vote at 10,000 members; 100,000 would take
// minutes for its warm-up pass alone, and the target compares at 10,000.
void naive_crowds(benchmark::internal::Benchmark* b) {
  for (int n : {10, 100, 1000, 10000}) b->Arg(n);
}

}  // namespace

BENCHMARK_CAPTURE(BM_aggregator, mob, "mob")->Apply(crowds);
BENCHMARK_CAPTURE(BM_aggregator, leader, "leader")->Apply(crowds);
BENCHMARK_CAPTURE(BM_aggregator, majority, "majority")->Apply(crowds);
BENCHMARK_CAPTURE(BM_aggregator, borda, "borda")->Apply(crowds);
BENCHMARK_CAPTURE(BM_aggregator, weighted_borda, "weighted-borda")->Apply(crowds);
BENCHMARK_CAPTURE(BM_aggregator, kemeny, "kemeny")->Apply(crowds);
BENCHMARK_CAPTURE(BM_naive, majority_rescan, false)->Apply(naive_crowds);
BENCHMARK_CAPTURE(BM_naive, borda_rescan, true)->Apply(naive_crowds);

BENCHMARK_MAIN();
