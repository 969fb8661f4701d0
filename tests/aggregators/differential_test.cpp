// Every aggregator against its naive reference over random vote streams.
#include <catch2/catch.hpp>
#include <cstdlib>
#include <span>
#include <sstream>
#include <string_view>

#include "tests/aggregators/reference.hpp"
#include "tests/aggregators/streams.hpp"

using namespace crowddrone;

namespace {

struct Collect final : agg::DecisionSink {
  std::vector<ref::TimedDecision> out;
  void decide(double t_s, agg::Decision d) override { out.push_back({t_s, d}); }
};

std::string describe(const ref::TimedDecision& d) {
  std::ostringstream s;
  s.precision(17);
  s << "t=" << d.t_s << " (" << d.d.linear << "," << d.d.angular << ")";
  return s.str();
}

// Runs one stream through both; returns "" when the decision streams match.
std::string compare(std::string_view name, const ref::Stream& s) {
  auto fast = agg::make_aggregator(name, s.params);
  ref::Reference naive(name, s.params);
  Collect got;
  std::vector<ref::TimedDecision> want;
  for (const ref::StreamEvent& e : s.events) {
    if (e.leave) {
      fast->leave(e.t_s, e.member, got);
      naive.leave(e.t_s, e.member, want);
    } else {
      fast->vote(e.t_s, e.member, e.action, got);
      naive.vote(e.t_s, e.member, e.action, want);
    }
  }
  if (got.out == want) return {};
  std::size_t i = 0;
  while (i < got.out.size() && i < want.size() && got.out[i] == want[i]) ++i;
  std::ostringstream msg;
  msg << name << ": first difference at decision " << i << " of " << want.size() << ": fast "
      << (i < got.out.size() ? describe(got.out[i]) : "none") << ", reference "
      << (i < want.size() ? describe(want[i]) : "none");
  return msg.str();
}

}  // namespace

// CROWDDRONE_DIFF_STREAMS lowers the count for the sanitizer build, where the
// naive reference is ten times slower; the release run always does 10,000.
std::uint64_t stream_count() {
  const char* env = std::getenv("CROWDDRONE_DIFF_STREAMS");
  return env != nullptr ? std::strtoull(env, nullptr, 10) : 10'000;
}

// The aggregators under test: every name the registry knows, so that a new
// aggregator cannot go untested. "" when each has a naive reference, else
// what is missing.
std::string missing_references(std::span<const std::string_view> names) {
  std::string missing;
  for (std::string_view name : names)
    if (!ref::Reference::has_reference(name))
      missing += (missing.empty() ? "" : ", ") + std::string(name);
  if (missing.empty()) return {};
  return "no naive reference in tests/aggregators/reference.cpp for the registered aggregator(s) " +
         missing + ": write one, from the equations, before registering it";
}

TEST_CASE("every registered aggregator has a naive reference", "[aggregators]") {
  REQUIRE(agg::aggregator_names().size() >= 6);
  const std::string missing = missing_references(agg::aggregator_names());
  if (!missing.empty()) FAIL(missing);
  // The check itself can fail: a name without a reference is reported.
  const std::string_view with_new[] = {"mob", "copeland"};
  CHECK_THAT(missing_references(with_new), Catch::Contains("aggregator(s) copeland"));
}

TEST_CASE("every aggregator matches its naive reference on 10,000 random streams",
          "[aggregators]") {
  const std::span<const std::string_view> names = agg::aggregator_names();
  if (const std::string missing = missing_references(names); !missing.empty()) FAIL(missing);
  const std::uint64_t streams = stream_count();
  REQUIRE(streams >= 100);
  std::size_t events = 0;
  for (std::uint64_t seed = 1; seed <= streams; ++seed) {
    const ref::Stream s = ref::random_stream(seed);
    events += s.events.size();
    for (std::string_view name : names) {
      const std::string diff = compare(name, s);
      if (!diff.empty()) {
        INFO("seed " << seed << ", crowd " << s.crowd << ", window " << s.params.window_s
                     << ", alpha " << s.params.alpha << ", w0 " << s.params.w0);
        FAIL(diff);
      }
    }
  }
  // The streams must be substantial for the comparison to mean something.
  CHECK(events > 100 * streams);
}

TEST_CASE("the comparison detects a wrong aggregator", "[aggregators]") {
  // Feed the fast Majority a stream and the reference a Borda: they must differ,
  // or the differential test above could not fail.
  bool some_differ = false;
  for (std::uint64_t seed = 1; seed <= 50 && !some_differ; ++seed) {
    const ref::Stream s = ref::random_stream(seed);
    auto fast = agg::make_aggregator("majority", s.params);
    ref::Reference naive("borda", s.params);
    Collect got;
    std::vector<ref::TimedDecision> want;
    for (const ref::StreamEvent& e : s.events) {
      if (e.leave) continue;
      fast->vote(e.t_s, e.member, e.action, got);
      naive.vote(e.t_s, e.member, e.action, want);
    }
    some_differ = got.out != want;
  }
  CHECK(some_differ);
}
