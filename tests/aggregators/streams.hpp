// Random vote streams for the differential tests and the benchmark: crowds of
// 1 to 200, uneven rates, late joiners, bursts, equal timestamps (also exactly
// on the boundaries), silent members and members who leave and come back.
#pragma once

#include <cstdint>
#include <random>
#include <vector>

#include "aggregators/aggregator.hpp"

namespace crowddrone::ref {

struct StreamEvent {
  double t_s;
  agg::MemberId member;
  agg::Action action;
  bool leave;
};

struct Stream {
  agg::Params params;
  int crowd = 0;
  std::vector<StreamEvent> events;  // in time order
};

/// A random stream from `seed`; the same seed always gives the same stream.
Stream random_stream(std::uint64_t seed, std::size_t max_events = 400);

}  // namespace crowddrone::ref
