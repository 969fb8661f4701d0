#include "server/live/live_run.hpp"

#include <pthread.h>
#include <sched.h>

#include <algorithm>
#include <cmath>

#include "server/base/log.hpp"
#include "server/store/run_params.hpp"
#include "sim/scenario_rules.hpp"

namespace crowddrone::server {

void LatencyHistogram::add(double us) {
  const auto bin = static_cast<std::size_t>(std::max(0.0, us) / bin_us_);
  bins_[std::min(bin, bins_.size() - 1)] += 1;
  ++count_;
}

double LatencyHistogram::percentile(double p) const {
  if (count_ == 0) return 0;
  const auto rank = static_cast<std::uint64_t>(std::ceil(p / 100.0 * static_cast<double>(count_)));
  std::uint64_t seen = 0;
  for (std::size_t i = 0; i < bins_.size(); ++i) {
    seen += bins_[i];
    if (seen >= rank) return (static_cast<double>(i) + 1) * bin_us_;  // the bin's upper edge
  }
  return static_cast<double>(bins_.size()) * bin_us_;
}

LiveRun::Lease& LiveRun::Lease::operator=(Lease&& other) noexcept {
  if (this != &other) {
    release();
    run_ = std::exchange(other.run_, nullptr);
    member_ = other.member_;
    generation_ = other.generation_;
  }
  return *this;
}

void LiveRun::Lease::release() {
  if (run_ != nullptr) std::exchange(run_, nullptr)->leave(member_, generation_);
}

namespace {

// The demo's token key is the study's. A process-wide random one is enough
// when the store cannot keep it: the demo's members do not outlive the process.
std::string token_secret_for(const Config& config, Store* store) {
  if (!config.study.secret.empty()) return config.study.secret;
  if (store != nullptr) {
    try {
      return store->secret("study_secret");
    } catch (const StoreError& e) {
      log().warn("{}: session tokens are signed with a key of this process only", e.what());
    }
  }
  return random_hex(32);
}

}  // namespace

LiveRun::LiveRun(const Config& config, const sim::Scenario& scenario, Store* store, bool start)
    : config_(config), store_(store), token_secret_(token_secret_for(config, store)) {
  if (!config.run.bots.empty()) {
    sim::CrowdSpec bots = sim::parse_crowd_spec(config.run.bots);
    bot_kinds_ = std::move(bots.kinds);
    bot_model_ = bots.human;
  }
  next_member_ = static_cast<agg::MemberId>(bot_kinds_.size());
  // The idle arena: what the camera shows before the first run. Made here,
  // on the caller's thread, so that a bad aggregator's error reaches it.
  flight_ = std::make_unique<Flight>();
  flight_->scenario = &scenario;
  flight_->arena = std::make_unique<sim::Arena>(
      scenario, agg::make_aggregator(config.run.aggregator, config.run.params), config.run.arena,
      nullptr);
  flight_->over = true;
  if (start) begin(scenario, config.run.aggregator);
  publish();
  pose_ = {0, {scenario.start.x, scenario.start.y, 0}, scenario.start_yaw_rad};
  thread_ = std::thread([this] { loop(); });
}

std::int64_t LiveRun::log_run_start(const sim::Scenario& scenario, const std::string& aggregator) {
  if (store_ == nullptr) return run_id_.load() + 1;
  const Config::Run& run = config_.run;
  return store_->begin_run({scenario.name, aggregator,
                            encode(RunParams{run.params, run.arena, run.bots}),
                            static_cast<std::int64_t>(run.arena.seed), "live"});
}

std::int64_t LiveRun::begin(const sim::Scenario& scenario, const std::string& aggregator,
                            rows::RunOutcome ending) {
  agg::make_aggregator(aggregator, config_.run.params);  // throws on an unknown one
  const std::int64_t id = log_run_start(scenario, aggregator);
  std::lock_guard lock(inputs_mutex_);
  commands_.push_back({&scenario, aggregator, id, ending});
  active_ = true;
  run_id_.store(id);
  return id;
}

void LiveRun::end(rows::RunOutcome outcome) {
  std::lock_guard lock(inputs_mutex_);
  commands_.push_back({nullptr, {}, 0, outcome});
  active_ = false;
}

agg::MemberId LiveRun::member_of(const std::string& name) {
  std::lock_guard lock(inputs_mutex_);
  auto [it, inserted] = names_.try_emplace(name, next_member_);
  if (inserted) ++next_member_;
  return it->second;
}

bool LiveRun::knows(const std::string& name) const {
  std::lock_guard lock(inputs_mutex_);
  return names_.contains(name);
}

void LiveRun::start_flight(const Command& c) {
  if (flight_ && !flight_->over) end_flight(c.outcome);
  auto f = std::make_unique<Flight>();
  f->scenario = c.scenario;
  f->run = c.run;
  if (store_ != nullptr) f->recorder = std::make_unique<StoreObserver>(*store_, c.run);
  const sim::ArenaConfig& a = config_.run.arena;
  f->arena = std::make_unique<sim::Arena>(
      *c.scenario, agg::make_aggregator(c.aggregator, config_.run.params), a, f->recorder.get());
  f->crowd = std::make_unique<sim::Crowd>(bot_kinds_, a.seed + flights_++, 0, bot_model_);
  flight_ = std::move(f);
  last_votes_.clear();
  t_.store(0, std::memory_order_relaxed);
  finished_.store(false);
  loop_run_.store(c.run);
  if (store_ == nullptr) return;
  for (std::size_t i = 0; i < bot_kinds_.size(); ++i)
    store_->worker(c.run, static_cast<std::int64_t>(i), "bot-" + std::to_string(i),
                   std::string(sim::to_string(bot_kinds_[i])), 0.0);
  // The members connected now fly this run too, under the same ids.
  std::lock_guard lock(inputs_mutex_);
  for (const auto& [id, m] : members_)
    if (m.connected) store_->worker(c.run, id, keys_[id], "human", 0.0);
}

void LiveRun::end_flight(rows::RunOutcome outcome) {
  if (!flight_ || flight_->over) return;
  Flight& f = *flight_;
  f.over = true;
  const double t = f.arena->time_s();
  if (store_ == nullptr) return;
  {
    // Workers still connected when the run ends leave with it.
    std::lock_guard lock(inputs_mutex_);
    for (const auto& [id, m] : members_)
      if (m.connected) store_->worker_left(f.run, id, t);
  }
  store_->end_run(f.run, t, f.arena->finished() ? rows::RunOutcome::goal : outcome);
}

LiveRun::~LiveRun() { stop(); }

void LiveRun::stop() {
  stop_.store(true);
  if (thread_.joinable()) thread_.join();
}

LiveRun::Lease LiveRun::join(const std::string& name) {
  const auto now = Clock::now();
  std::lock_guard lock(inputs_mutex_);
  // Anonymous visitors get a fresh member that no name leads back to.
  const bool anonymous = name.empty();
  agg::MemberId id = next_member_;
  bool fresh = true;
  if (!anonymous) {
    auto [it, inserted] = names_.try_emplace(name, next_member_);
    id = it->second;
    fresh = inserted;
  }
  if (fresh) ++next_member_;
  const std::string key = anonymous ? "anonymous-" + std::to_string(id) : name;
  Member& m = members_[id];
  if (m.generation == 0) {  // new, or pruned after it left: a full bucket
    m.tokens = static_cast<double>(config_.limits.vote_burst);
    m.last = now;
  }
  if (!m.connected) ++humans_connected_;
  const bool was_connected = m.connected;
  m.connected = true;
  m.generation = ++next_generation_;
  keys_[id] = key;
  // Logged once per run: a worker's second socket is the same member.
  if (store_ != nullptr && active_ && (fresh || !was_connected))
    store_->worker(run_id_.load(), id, key, "human", time_s());
  return Lease(this, id, m.generation);
}

void LiveRun::leave(agg::MemberId member, std::uint64_t generation) {
  std::lock_guard lock(inputs_mutex_);
  auto it = members_.find(member);
  // Only the member's newest lease ends it; and after the run, nothing does.
  if (ended_ || it == members_.end() || !it->second.connected ||
      it->second.generation != generation)
    return;
  it->second.connected = false;
  --humans_connected_;
  const auto now = Clock::now();
  departures_.push_back({member, generation, now});
  inputs_.push_back({member, agg::Action::forward, true, now});
  if (store_ != nullptr && active_) store_->worker_left(run_id_.load(), member, time_s());
}

void LiveRun::prune(Clock::time_point now) {
  const auto window = std::chrono::duration_cast<Clock::duration>(
      std::chrono::duration<double>(config_.run.params.window_s));
  while (!departures_.empty() && now - departures_.front().at > window) {
    const Departure d = departures_.front();
    departures_.pop_front();
    auto it = members_.find(d.member);
    if (it == members_.end() || it->second.connected || it->second.generation != d.generation)
      continue;  // came back since
    // The aggregator keeps a returning worker's weight (its own compact
    // table) and names_ keeps a named worker's member id.
    members_.erase(it);
    keys_.erase(d.member);
  }
}

VoteResult LiveRun::vote(agg::MemberId member, agg::Action action) {
  const auto now = Clock::now();
  std::lock_guard lock(inputs_mutex_);
  if (ended_ || !active_) return VoteResult::finished;
  auto it = members_.find(member);
  if (it == members_.end() || !it->second.connected) return VoteResult::not_joined;
  Member& m = it->second;
  const double dt = std::chrono::duration<double>(now - m.last).count();
  m.tokens =
      std::min<double>(config_.limits.vote_burst, m.tokens + dt * config_.limits.votes_per_s);
  m.last = now;
  if (m.tokens < 1.0) {
    ++rejected_;
    if (store_ != nullptr)
      store_->vote(run_id_.load(), time_s(), member, action, false, "rate_limited");
    return VoteResult::rate_limited;
  }
  m.tokens -= 1.0;
  ++accepted_;
  inputs_.push_back({member, action, false, now});
  return VoteResult::accepted;
}

std::shared_ptr<const LiveState> LiveRun::state() const {
  std::lock_guard lock(state_mutex_);
  return state_;
}

void LiveRun::frame_encoded(std::uint64_t step, Clock::time_point at) { seen(step, at); }

void LiveRun::frame_skipped(std::uint64_t step) { seen(step, std::nullopt); }

void LiveRun::video_lag(rows::VideoLag row) {
  row.run = run_id();
  if (store_ != nullptr) store_->append(std::move(row));
}

void LiveRun::seen(std::uint64_t step, std::optional<Clock::time_point> at) {
  std::lock_guard lock(pose_mutex_);
  for (; !unseen_.empty() && unseen_.front().step <= step; unseen_.pop_front())
    if (at)
      to_frame_.add(
          std::chrono::duration<double, std::micro>(*at - unseen_.front().arrived).count());
}

LivePose LiveRun::pose() const {
  std::lock_guard lock(pose_mutex_);
  return pose_;
}

LiveRun::Stats LiveRun::stats() const {
  Stats s;
  {
    std::lock_guard lock(inputs_mutex_);
    s.votes_accepted = accepted_;
    s.votes_rejected = rejected_;
    s.humans_connected = humans_connected_;
    s.members_tracked = members_.size();
  }
  {
    std::lock_guard lock(pose_mutex_);
    s.frame_p50_ms = to_frame_.percentile(50) / 1000;
    s.frame_p95_ms = to_frame_.percentile(95) / 1000;
    s.frame_p99_ms = to_frame_.percentile(99) / 1000;
    s.frame_samples = to_frame_.count();
  }
  std::lock_guard lock(state_mutex_);
  s.latency_p50_us = latency_.percentile(50);
  s.latency_p99_us = latency_.percentile(99);
  s.latency_samples = latency_.count();
  s.steps = steps_;
  s.late_steps = late_steps_;
  return s;
}

void LiveRun::publish() {
  const sim::Arena& arena = *flight_->arena;
  const sim::Scenario& scenario = *flight_->scenario;
  auto st = std::make_shared<LiveState>();
  st->scenario = &scenario;
  st->run = flight_->run;
  st->active = !flight_->over;
  st->held = held_.load(std::memory_order_relaxed);
  st->aggregator = std::string(arena.aggregator().name());
  const sim::DroneState& d = arena.drone();
  const sim::Progress& p = arena.progress();
  protocol::State& s = st->shared;
  s.t_s = arena.time_s();
  s.position_m = d.position_m;
  s.yaw_rad = d.yaw_rad();
  s.executing = arena.executing();
  s.scenario = scenario.name;
  const sim::ProgressSummary summary = sim::summarize(scenario, p);  // the kind's own words
  s.rings_passed = summary.rings_passed;
  s.next_ring = summary.next_ring_id;
  s.distance_m = arena.distance_to_target_m();
  s.walls = summary.walls_spawned;
  s.collisions = summary.collisions;
  s.finished = arena.finished();
  st->progress = p;
  const agg::Snapshot snap = arena.aggregator().snapshot();
  s.tallies = snap.counts;
  s.leader = snap.leader;
  {
    std::lock_guard lock(inputs_mutex_);
    prune(Clock::now());
    s.crowd = static_cast<int>(humans_connected_ + (st->active ? bot_kinds_.size() : 0));
  }
  for (const auto& m : snap.members)
    if (m.connected) st->members[m.id].weight = m.weight;
  for (const auto& [id, a] : last_votes_) st->members[id].last_vote = a;
  std::lock_guard lock(state_mutex_);
  state_ = std::move(st);
}

void LiveRun::watch_store() {
  if (store_ == nullptr) return;
  const StoreStats now = store_->stats();
  if (now.degraded && !watched_.degraded)
    log().error("store: cannot write ({}); {} rows pending", now.error_now, now.pending);
  else if (!now.degraded && watched_.degraded)
    log().warn("store: writing again ({} rows pending)", now.pending);
  if (now.files_recreated > watched_.files_recreated)
    log().error("store: {} was deleted; recreated it ({})", store_->path().string(),
                now.last_error);
  if (now.rows_dropped > watched_.rows_dropped)
    log().error("store: {} rows lost ({} in all)", now.rows_dropped - watched_.rows_dropped,
                now.rows_dropped);
  watched_ = now;
}

namespace {

// The control loop gives its real-time priority back; returns false (the
// loop's new `realtime`).
bool normal_priority(double amount, const char* what) {
  sched_param p{};
  ::pthread_setschedparam(::pthread_self(), SCHED_OTHER, &p);
  log().warn("control loop: {:.0f} {}; back to normal priority", amount, what);
  return false;
}

}  // namespace

void LiveRun::loop() {
  ::pthread_setname_np(::pthread_self(), "crowddrone-loop");  // in top -H and perf
  // Real-time priority where permitted: a step is never queued behind the
  // sockets' and the camera's threads on a busy core. A loop that cannot
  // keep up gives it back (a real-time thread that never sleeps would starve
  // the rest of its core).
  bool realtime = false;
  if (config_.server.realtime_loop) {
    sched_param p{};
    p.sched_priority = 1;
    realtime = ::pthread_setschedparam(::pthread_self(), SCHED_FIFO, &p) == 0;
    if (realtime)
      log().info("control loop: real-time priority (SCHED_FIFO 1)");
    else
      log().info(
          "control loop: normal priority (SCHED_FIFO is not permitted: CAP_SYS_NICE or "
          "RLIMIT_RTPRIO >= 1 would give it)");
  }
  const sim::ArenaConfig& a = config_.run.arena;
  const auto publish_every =
      std::max<std::int64_t>(1, std::llround(1.0 / (config_.server.state_hz * a.dt_s)));
  std::vector<Input> batch;
  batch.reserve(4096);
  std::vector<Command> commands;
  const auto start = Clock::now();
  const auto dt = std::chrono::duration<double>(a.dt_s);
  const auto watch_every = std::max<std::int64_t>(1, std::llround(1.0 / a.dt_s));  // 1 s
  Clock::duration busy{};  // the loop's work (not its sleep) since `window`
  auto window = Clock::now();
  for (std::int64_t k = 0; !stop_.load(std::memory_order_relaxed); ++k) {
    const auto due = start + std::chrono::duration_cast<Clock::duration>(k * dt);
    const auto now = Clock::now();
    bool late = false;
    if (now < due)
      std::this_thread::sleep_until(due);
    else
      late = now - due > std::chrono::milliseconds(1);
    if (realtime && now - due > std::chrono::milliseconds(20))
      realtime = normal_priority(std::chrono::duration<double, std::milli>(now - due).count(),
                                 "ms behind the clock");
    const auto work_start = Clock::now();
    {
      std::lock_guard lock(inputs_mutex_);
      batch.swap(inputs_);
      commands.swap(commands_);
    }
    for (const Command& c : commands) {
      if (c.scenario != nullptr)
        start_flight(c);
      else
        end_flight(c.outcome);
    }
    commands.clear();
    const bool flying = !flight_->over;
    sim::Arena& arena = *flight_->arena;
    for (const Input& in : batch) {
      if (in.leave) {
        if (flying) arena.member_left(in.member);
        last_votes_.erase(in.member);
      } else if (flying) {
        arena.submit_vote(in.member, in.action);
        last_votes_[in.member] = in.action;
      }
    }
    if (flying && !arena.finished()) {
      arena.set_held(held_.load(std::memory_order_relaxed));
      flight_->crowd->poll(arena);
      arena.step();
    }
    finished_.store(arena.finished(), std::memory_order_relaxed);
    const auto done = Clock::now();
    {
      std::lock_guard lock(state_mutex_);
      for (const Input& in : batch)
        if (!in.leave && flying)
          latency_.add(std::chrono::duration<double, std::micro>(done - in.arrived).count());
      ++steps_;
      late_steps_ += late ? 1 : 0;
    }
    t_.store(arena.time_s(), std::memory_order_relaxed);
    {
      std::lock_guard lock(pose_mutex_);
      const auto step = static_cast<std::uint64_t>(k);
      pose_ = {arena.time_s(), arena.drone().position_m, arena.drone().yaw_rad(), step};
      for (const Input& in : batch)
        if (!in.leave && flying) unseen_.push_back({step, in.arrived});
      while (unseen_.size() > max_unseen) unseen_.pop_front();
    }
    batch.clear();
    if (k % publish_every == 0) publish();
    if (k % watch_every == 0) watch_store();
    // Busy more than half of a second (steps that keep up, but only just)
    // is too much for a real-time thread: the rest of its core would starve.
    // (Not at the first step: its window is that step alone, busy throughout.)
    busy += Clock::now() - work_start;
    if (k % watch_every == 0) {
      const double share =
          std::chrono::duration<double>(busy).count() /
          std::max(1e-9, std::chrono::duration<double>(Clock::now() - window).count());
      if (realtime && k > 0 && share > 0.5)
        realtime = normal_priority(100 * share, "% of the time busy");
      busy = {};
      window = Clock::now();
    }
  }
  end_flight(rows::RunOutcome::stopped);
  publish();
  watch_store();
  std::lock_guard lock(inputs_mutex_);
  ended_ = true;
}

}  // namespace crowddrone::server
