// The live control loop: one thread owns the arena (and the in-process bots)
// and steps it at dt against the wall clock. Sessions on the network threads
// only queue votes here, under a mutex, and read what the loop publishes: the
// state every worker sees (10 Hz) and the drone's pose (every step, latest
// wins, for the camera).
//
// Votes are stamped with run time when the control loop takes them (at the
// next step, <= 1 ms later). A per-worker token bucket (limits.votes_per_s,
// limits.vote_burst) rejects floods; rejected votes are logged with their
// reason and never reach the aggregator.
//
// Membership: join() hands a session a Lease; the member stays connected for
// as long as its newest lease lives. Only that lease's end disconnects the
// member, so a stale socket timing out never locks out the worker's new one,
// and a second join keeps the rate-limit bucket it had. State of members gone
// longer than the window is pruned, so a server that has seen many visitors
// costs no more than one that has seen few.
//
// Runs: in demo mode (the constructor's `start` true) one run starts at once
// and lasts until stop(). A study flies a plan: begin() ends the current run
// (if any) and starts the next one with the same members (same ids, so a
// worker keeps its identity across runs), end() ends it and leaves the loop
// idle (the drone shown where it stopped; votes refused) until the next begin().
#pragma once

#include <array>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <deque>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <unordered_map>
#include <vector>

#include "server/base/config.hpp"
#include "server/live/protocol.hpp"
#include "server/store/store.hpp"
#include "sim/arena.hpp"
#include "sim/bots.hpp"

namespace crowddrone::server {

/// What the control loop publishes at state_hz.
struct LiveState {
  protocol::State shared;                   ///< what every worker sees
  sim::Progress progress;                   ///< the scenario's state, for the camera
  const sim::Scenario* scenario = nullptr;  ///< the run's (outlives the LiveRun)
  std::int64_t run = 0;                     ///< the run's id; 0 before the first
  std::string aggregator;                   ///< the run's (its registry name)
  bool active = false;                      ///< a run is on (false: idle between runs)
  bool held = false;                        ///< the admin holds the drone
  struct Member {
    double weight = 0;
    std::optional<agg::Action> last_vote;
  };
  std::unordered_map<agg::MemberId, Member> members;  ///< connected members only
};

/// The drone's pose, published every step (latest wins).
struct LivePose {
  double t_s = 0;
  sim::Vec3 position_m;
  double yaw_rad = 0;
  std::uint64_t step = 0;  ///< the control loop's step that left the drone here
};

enum class VoteResult { accepted, rate_limited, not_joined, finished };

/// A latency distribution: a fixed histogram of 2000 bins of `bin_us`
/// microseconds each (the last bin is the overflow), no allocation.
/// Vote to decision uses 10 us bins (up to 20 ms), vote to frame 250 us (0.5 s).
class LatencyHistogram {
 public:
  explicit LatencyHistogram(double bin_us = 10) : bin_us_(bin_us) {}
  void add(double us);
  double percentile(double p) const;  ///< microseconds, the bin's upper edge
  std::uint64_t count() const { return count_; }

 private:
  double bin_us_;
  std::array<std::uint64_t, 2000> bins_{};
  std::uint64_t count_ = 0;
};

class LiveRun {
 public:
  /// Starts the control loop. `store` may be null (then nothing is logged).
  /// With `start`, the run of config.run starts at once (demo mode); without,
  /// the loop idles on `scenario` until begin(). Scenarios outlive the LiveRun.
  LiveRun(const Config& config, const sim::Scenario& scenario, Store* store, bool start = true);
  ~LiveRun();  // stops the loop and ends the run in the store
  LiveRun(const LiveRun&) = delete;
  LiveRun& operator=(const LiveRun&) = delete;

  /// A session's hold on its member: the member is connected while its newest
  /// lease lives; destroying that lease disconnects it. Move-only.
  class Lease {
   public:
    Lease() = default;
    Lease(Lease&& other) noexcept { *this = std::move(other); }
    Lease& operator=(Lease&& other) noexcept;
    ~Lease() { release(); }
    Lease(const Lease&) = delete;
    Lease& operator=(const Lease&) = delete;
    agg::MemberId member() const { return member_; }
    explicit operator bool() const { return run_ != nullptr; }
    void release();

   private:
    friend class LiveRun;
    Lease(LiveRun* run, agg::MemberId member, std::uint64_t generation)
        : run_(run), member_(member), generation_(generation) {}
    LiveRun* run_ = nullptr;
    agg::MemberId member_ = 0;
    std::uint64_t generation_ = 0;
  };

  /// A worker connects; the same name (an MTurk workerId) gets the same
  /// member back, an empty name a fresh anonymous member. The LiveRun must
  /// outlive the lease.
  Lease join(const std::string& name);
  VoteResult vote(agg::MemberId member, agg::Action action);

  /// Ends the current run (logged with outcome `ending`, or "goal" when it
  /// reached it) and starts one of `scenario` with `aggregator`; returns its
  /// run id. From any thread; the loop takes it at its next step. Throws on an
  /// unknown aggregator.
  std::int64_t begin(const sim::Scenario& scenario, const std::string& aggregator,
                     rows::RunOutcome ending = rows::RunOutcome::completed);
  /// Ends the current run with `outcome`; the loop idles until begin().
  void end(rows::RunOutcome outcome);
  /// The member id `name` has (or will get when it joins): the same in every run.
  agg::MemberId member_of(const std::string& name);
  /// Whether `name` has a member already (it joined, or member_of named it).
  bool knows(const std::string& name) const;
  /// The key the demo signs a named member's session token with (study::make_token):
  /// study.secret, else the study's key kept in the store ("study_secret"), else (no
  /// store, or one that cannot keep it) a random key for this process. Set at construction.
  const std::string& token_secret() const { return token_secret_; }
  /// The admin holds the drone (votes still counted and logged, no decision
  /// executed) or releases it; it stays held across runs until released.
  void hold(bool on) { held_.store(on); }
  bool held() const { return held_.load(); }
  /// Whether the current run's scenario reached its goal.
  bool finished() const { return current() && finished_.load(std::memory_order_relaxed); }

  std::shared_ptr<const LiveState> state() const;
  LivePose pose() const;
  /// The camera: a JPEG of the pose of `step` was encoded at `at`. Every vote
  /// counted at or before that step has now been seen: its arrival-to-frame
  /// time is a sample of the vote-to-frame latency.
  void frame_encoded(std::uint64_t step, std::chrono::steady_clock::time_point at);
  /// The camera drew nothing for the pose of `step` (nobody watches): the
  /// votes counted up to it will never be seen, and give no sample.
  void frame_skipped(std::uint64_t step);
  /// Logs a worker's video lag window (rows::VideoLag), with the current run.
  void video_lag(rows::VideoLag row);
  std::int64_t run_id() const { return run_id_.load(); }
  /// The current run's scenario (or the idle one).
  const sim::Scenario& scenario() const { return *state()->scenario; }
  /// Run time of the current run (0 from begin() until the loop starts it).
  double time_s() const { return current() ? t_.load(std::memory_order_relaxed) : 0.0; }

  struct Stats {
    std::uint64_t votes_accepted = 0, votes_rejected = 0;
    double latency_p50_us = 0, latency_p99_us = 0;
    std::uint64_t latency_samples = 0;
    /// A vote's arrival to the first encoded frame whose pose follows the decision it fed.
    double frame_p50_ms = 0, frame_p95_ms = 0, frame_p99_ms = 0;
    std::uint64_t frame_samples = 0;
    std::uint64_t steps = 0, late_steps = 0;  ///< steps that started > 1 ms behind the clock
    std::size_t humans_connected = 0;
    std::size_t members_tracked = 0;  ///< connected, or gone less than a window ago
  };
  Stats stats() const;

  /// Ends the run now (SIGINT/SIGTERM): the loop stops, the end is logged.
  void stop();

 private:
  using Clock = std::chrono::steady_clock;
  struct Input {
    agg::MemberId member;
    agg::Action action;
    bool leave;
    Clock::time_point arrived;
  };
  struct Member {
    double tokens = 0;  ///< the rate limit's bucket
    Clock::time_point last;
    std::uint64_t generation = 0;  ///< of the newest lease
    bool connected = false;
  };
  struct Departure {
    agg::MemberId member;
    std::uint64_t generation;
    Clock::time_point at;
  };

  // What begin() and end() ask of the loop.
  struct Command {
    const sim::Scenario* scenario = nullptr;  // null: end the run
    std::string aggregator;
    std::int64_t run = 0;
    rows::RunOutcome outcome =
        rows::RunOutcome::completed;  // end: the run's; begin: the previous run's
  };
  // One run being flown (control loop only).
  struct Flight {
    const sim::Scenario* scenario = nullptr;
    std::int64_t run = 0;
    std::unique_ptr<StoreObserver> recorder;
    std::unique_ptr<sim::Arena> arena;
    std::unique_ptr<sim::Crowd> crowd;
    bool over = false;  // ended: shown where it stopped, no longer stepped
  };

  // Whether the loop flies the run begin() last started (t_ is its time).
  bool current() const { return loop_run_.load() == run_id_.load(); }
  void leave(agg::MemberId member, std::uint64_t generation);
  void prune(Clock::time_point now);  // under inputs_mutex_
  std::int64_t log_run_start(const sim::Scenario& scenario, const std::string& aggregator);
  void start_flight(const Command& c);        // control loop
  void end_flight(rows::RunOutcome outcome);  // control loop
  void loop();
  void publish();
  void watch_store();  // logs the store's problems once a second (control loop)
  // Votes counted up to `step` are shown (a frame encoded `at`) or never will be.
  void seen(std::uint64_t step, std::optional<Clock::time_point> at);

  std::unordered_map<agg::MemberId, agg::Action> last_votes_;  // control loop only
  StoreStats watched_;                                         // control loop only
  std::unique_ptr<Flight> flight_;                             // control loop only
  std::uint64_t flights_ = 0;                                  // control loop only

  Config config_;
  Store* store_;
  std::string token_secret_;
  std::atomic<std::int64_t> run_id_{0};
  std::atomic<std::int64_t> loop_run_{0};  // the run the loop flies (or last flew)
  std::atomic<bool> finished_{false};
  std::atomic<bool> held_{false};
  std::vector<sim::BotKind> bot_kinds_;
  sim::HumanModel bot_model_;  // what human bots follow

  mutable std::mutex inputs_mutex_;
  std::vector<Input> inputs_;
  std::unordered_map<std::string, agg::MemberId> names_;  // named workers only
  std::unordered_map<agg::MemberId, std::string> keys_;   // a human member's name in the log
  std::vector<Command> commands_;                         // for the loop, in order
  bool active_ = false;                                   // a run is on (as of the last command)
  std::unordered_map<agg::MemberId, Member> members_;
  std::deque<Departure> departures_;  // in time order, for pruning
  std::size_t humans_connected_ = 0;
  agg::MemberId next_member_ = 0;
  std::uint64_t next_generation_ = 0;
  std::uint64_t accepted_ = 0, rejected_ = 0;
  bool ended_ = false;  // the loop has stopped: leases end quietly

  mutable std::mutex state_mutex_;
  std::shared_ptr<const LiveState> state_;
  LatencyHistogram latency_;  // guarded by state_mutex_
  std::uint64_t steps_ = 0, late_steps_ = 0;

  // The arrivals of the votes counted at each step, until a frame shows
  // them (bounded: past max_unseen the oldest are dropped unmeasured).
  struct Unseen {
    std::uint64_t step;
    Clock::time_point arrived;
  };
  static constexpr std::size_t max_unseen = 1 << 17;
  mutable std::mutex pose_mutex_;
  LivePose pose_;
  std::deque<Unseen> unseen_;       // guarded by pose_mutex_
  LatencyHistogram to_frame_{250};  // guarded by pose_mutex_

  std::atomic<double> t_{0.0};
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

}  // namespace crowddrone::server
