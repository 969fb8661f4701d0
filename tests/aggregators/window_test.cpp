// The window's building blocks against plain containers.
#include <catch2/catch.hpp>
#include <deque>
#include <random>

#include "aggregators/latest_votes.hpp"
#include "aggregators/ring_buffer.hpp"

using namespace crowddrone::agg;

TEST_CASE("RingBuffer behaves as a deque through growth and wrap-around", "[aggregators]") {
  RingBuffer<int> ring;
  std::deque<int> plain;
  std::mt19937 rng(7);
  for (int i = 0; i < 100'000; ++i) {
    if (plain.empty() || rng() % 3 != 0) {
      ring.push_back(i);
      plain.push_back(i);
    } else {
      ring.pop_front();
      plain.pop_front();
    }
    REQUIRE(ring.size() == plain.size());
    if (!plain.empty()) {
      REQUIRE(ring.front() == plain.front());
      REQUIRE(ring[plain.size() - 1] == plain.back());
    }
  }
}

TEST_CASE("LatestVotes keeps its invariants under random votes, leaves and recalculations",
          "[aggregators]") {
  std::mt19937 rng(11);
  LatestVotes w(2.0, 0.5);
  double t = 0;
  for (int i = 0; i < 20'000; ++i) {
    t += std::uniform_real_distribution<>(0, 0.05)(rng);
    w.expire(t);
    const auto m = static_cast<MemberId>(rng() % 40);
    switch (rng() % 10) {
      case 0: w.leave(m); break;
      case 1: w.recalculate_weights(0.9); break;
      default: w.add(t, m, static_cast<Action>(rng() % 4));
    }
    REQUIRE(w.check_invariants());
  }
  // A window two seconds long at ~40 votes/s holds far fewer than all 40 members' ever.
  CHECK(w.active() <= 40);
  w.expire(t + 2.0);
  CHECK(w.active() == 0);
  CHECK(w.check_invariants());
}
