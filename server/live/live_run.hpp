// The live control loop: one thread owns the arena (and the in-process bots)
// and steps it at dt against the wall clock. Sessions on the network threads
// only queue votes here, under a mutex, and read the latest published state;
// the render thread reads the same state for the camera.
//
// Votes are stamped with run time when the control loop takes them (at the
// next step, <= 1 ms later). A per-worker token bucket (limits.votes_per_s,
// limits.vote_burst) rejects floods; rejected votes are logged with their
// reason and never reach the aggregator.
#pragma once

#include <array>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <unordered_map>
#include <vector>

#include "server/live/config.hpp"
#include "server/store/store.hpp"
#include "sim/arena.hpp"
#include "sim/bots.hpp"

namespace crowddrone::server {

/// What every worker sees, published by the control loop at state_hz.
struct LiveState {
  double t_s = 0;
  sim::Vec3 position_m;
  double yaw_rad = 0;
  std::optional<agg::Decision> executing;
  int crowd = 0;  ///< connected members, humans and bots
  std::array<int, agg::action_count> tallies{};
  std::optional<agg::MemberId> leader;
  sim::Progress progress;
  double distance_m = 0;  ///< to the next ring or the goal
  bool finished = false;
  struct Member {
    double weight = 0;
    std::optional<agg::Action> last_vote;
  };
  std::unordered_map<agg::MemberId, Member> members;
  std::string common_json;  ///< the state message up to ,"you":
};

enum class VoteResult { accepted, rate_limited, not_joined, finished };

/// Vote-to-decision latency: from a vote's arrival to the end of the step
/// that counted it, in microseconds; a fixed histogram, no allocation.
class LatencyHistogram {
 public:
  void add(double us);
  double percentile(double p) const;  ///< microseconds
  std::uint64_t count() const { return count_; }

 private:
  std::array<std::uint64_t, 2000> bins_{};  // 10 us each, up to 20 ms; the last bin is overflow
  std::uint64_t count_ = 0;
};

class LiveRun {
 public:
  /// Starts the control loop. `store` may be null (then nothing is logged).
  LiveRun(const Config& config, const sim::Scenario& scenario, Store* store);
  ~LiveRun();  // stops the loop and ends the run in the store
  LiveRun(const LiveRun&) = delete;
  LiveRun& operator=(const LiveRun&) = delete;

  /// A worker connects; the same name (an MTurk workerId) gets the same member back.
  agg::MemberId join(const std::string& name);
  void leave(agg::MemberId member);
  VoteResult vote(agg::MemberId member, agg::Action action);

  std::shared_ptr<const LiveState> state() const;
  std::int64_t run_id() const { return run_id_; }
  const sim::Scenario& scenario() const { return scenario_; }
  double time_s() const { return t_.load(std::memory_order_relaxed); }

  struct Stats {
    std::uint64_t votes_accepted = 0, votes_rejected = 0;
    double latency_p50_us = 0, latency_p99_us = 0;
    std::uint64_t latency_samples = 0;
    std::uint64_t steps = 0, late_steps = 0;  ///< steps that started > 1 ms behind the clock
  };
  Stats stats() const;

  /// Ends the run now (SIGINT/SIGTERM): the loop stops, the end is logged.
  void stop();

 private:
  struct Input {
    agg::MemberId member;
    agg::Action action;
    bool leave;
    std::chrono::steady_clock::time_point arrived;
  };
  struct Bucket {
    double tokens;
    std::chrono::steady_clock::time_point last;
    bool connected = true;
  };

  void loop();
  void publish(const sim::Arena& arena);

  std::unordered_map<agg::MemberId, agg::Action> last_votes_;  // control loop only

  Config config_;
  const sim::Scenario& scenario_;
  Store* store_;
  std::int64_t run_id_ = 0;
  std::unique_ptr<StoreObserver> recorder_;
  std::vector<sim::BotKind> bot_kinds_;

  mutable std::mutex inputs_mutex_;
  std::vector<Input> inputs_;
  std::unordered_map<std::string, agg::MemberId> names_;
  std::unordered_map<agg::MemberId, Bucket> buckets_;
  agg::MemberId next_member_ = 0;
  std::uint64_t accepted_ = 0, rejected_ = 0;

  mutable std::mutex state_mutex_;
  std::shared_ptr<const LiveState> state_;
  LatencyHistogram latency_;  // guarded by state_mutex_
  std::uint64_t steps_ = 0, late_steps_ = 0;

  std::atomic<double> t_{0.0};
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

}  // namespace crowddrone::server
