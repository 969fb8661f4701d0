#include "server/live/live_run.hpp"

#include <cmath>
#include <nlohmann/json.hpp>

namespace crowddrone::server {

namespace {
using Clock = std::chrono::steady_clock;

}  // namespace

void LatencyHistogram::add(double us) {
  const auto bin = static_cast<std::size_t>(std::max(0.0, us) / 10.0);
  bins_[std::min(bin, bins_.size() - 1)] += 1;
  ++count_;
}

double LatencyHistogram::percentile(double p) const {
  if (count_ == 0) return 0;
  const auto rank = static_cast<std::uint64_t>(std::ceil(p / 100.0 * static_cast<double>(count_)));
  std::uint64_t seen = 0;
  for (std::size_t i = 0; i < bins_.size(); ++i) {
    seen += bins_[i];
    if (seen >= rank) return (static_cast<double>(i) + 1) * 10.0;  // the bin's upper edge
  }
  return static_cast<double>(bins_.size()) * 10.0;
}

LiveRun::LiveRun(const Config& config, const sim::Scenario& scenario, Store* store)
    : config_(config), scenario_(scenario), store_(store) {
  if (!config.run.bots.empty()) bot_kinds_ = sim::parse_crowd(config.run.bots);
  next_member_ = static_cast<agg::MemberId>(bot_kinds_.size());
  // Validate the aggregator here, on the caller's thread, so errors reach it.
  agg::make_aggregator(config.run.aggregator, config.run.params);
  if (store_ != nullptr) {
    run_id_ =
        store_->begin_run({scenario.name, config.run.aggregator,
                           run_params_json(config.run.params, config.run.arena, config.run.bots),
                           static_cast<std::int64_t>(config.run.arena.seed), "live"});
    recorder_ = std::make_unique<StoreObserver>(*store_, run_id_);
    for (std::size_t i = 0; i < bot_kinds_.size(); ++i)
      store_->worker(run_id_, static_cast<std::int64_t>(i), "bot-" + std::to_string(i),
                     std::string(sim::to_string(bot_kinds_[i])), 0.0);
  }
  state_ = std::make_shared<const LiveState>();
  thread_ = std::thread([this] { loop(); });
}

LiveRun::~LiveRun() { stop(); }

void LiveRun::stop() {
  stop_.store(true);
  if (thread_.joinable()) thread_.join();
}

agg::MemberId LiveRun::join(const std::string& name) {
  std::lock_guard lock(inputs_mutex_);
  auto [it, fresh] = names_.try_emplace(name, next_member_);
  if (fresh) ++next_member_;
  buckets_[it->second] = {static_cast<double>(config_.limits.vote_burst), Clock::now(), true};
  if (store_ != nullptr && fresh) store_->worker(run_id_, it->second, name, "human", time_s());
  return it->second;
}

void LiveRun::leave(agg::MemberId member) {
  std::lock_guard lock(inputs_mutex_);
  auto it = buckets_.find(member);
  if (it == buckets_.end() || !it->second.connected) return;
  it->second.connected = false;
  inputs_.push_back({member, agg::Action::forward, true, Clock::now()});
  if (store_ != nullptr) store_->worker_left(run_id_, member, time_s());
}

VoteResult LiveRun::vote(agg::MemberId member, agg::Action action) {
  const auto now = Clock::now();
  std::lock_guard lock(inputs_mutex_);
  auto it = buckets_.find(member);
  if (it == buckets_.end() || !it->second.connected) return VoteResult::not_joined;
  Bucket& b = it->second;
  const double dt = std::chrono::duration<double>(now - b.last).count();
  b.tokens =
      std::min<double>(config_.limits.vote_burst, b.tokens + dt * config_.limits.votes_per_s);
  b.last = now;
  if (b.tokens < 1.0) {
    ++rejected_;
    if (store_ != nullptr) store_->vote(run_id_, time_s(), member, action, false, "rate_limited");
    return VoteResult::rate_limited;
  }
  b.tokens -= 1.0;
  ++accepted_;
  inputs_.push_back({member, action, false, now});
  return VoteResult::accepted;
}

std::shared_ptr<const LiveState> LiveRun::state() const {
  std::lock_guard lock(state_mutex_);
  return state_;
}

LiveRun::Stats LiveRun::stats() const {
  Stats s;
  {
    std::lock_guard lock(inputs_mutex_);
    s.votes_accepted = accepted_;
    s.votes_rejected = rejected_;
  }
  std::lock_guard lock(state_mutex_);
  s.latency_p50_us = latency_.percentile(50);
  s.latency_p99_us = latency_.percentile(99);
  s.latency_samples = latency_.count();
  s.steps = steps_;
  s.late_steps = late_steps_;
  return s;
}

void LiveRun::publish(const sim::Arena& arena) {
  auto st = std::make_shared<LiveState>();
  const sim::DroneState& d = arena.drone();
  st->t_s = arena.time_s();
  st->position_m = d.position_m;
  st->yaw_rad = d.yaw_rad();
  st->executing = arena.executing();
  st->progress = arena.progress();
  st->distance_m = arena.distance_to_target_m();
  st->finished = arena.finished();
  const agg::Snapshot snap = arena.aggregator().snapshot();
  st->tallies = snap.counts;
  st->leader = snap.leader;
  {
    std::lock_guard lock(inputs_mutex_);
    int humans = 0;
    for (const auto& [id, b] : buckets_) humans += b.connected ? 1 : 0;
    st->crowd = humans + static_cast<int>(bot_kinds_.size());
  }
  for (const auto& m : snap.members) st->members[m.id].weight = m.weight;
  for (const auto& [id, a] : last_votes_) st->members[id].last_vote = a;

  nlohmann::ordered_json j;
  j["type"] = "state";
  j["t"] = std::round(st->t_s * 1000) / 1000;
  j["pose"] = {
      {"x", d.position_m.x}, {"y", d.position_m.y}, {"z", d.position_m.z}, {"yaw", st->yaw_rad}};
  j["executing"] = st->executing ? nlohmann::ordered_json{{"linear", st->executing->linear},
                                                          {"angular", st->executing->angular}}
                                 : nlohmann::ordered_json(nullptr);
  j["crowd"] = st->crowd;
  j["tallies"] = {{"forward", st->tallies[0]},
                  {"backward", st->tallies[1]},
                  {"left", st->tallies[2]},
                  {"right", st->tallies[3]}};
  j["leader"] = st->leader ? nlohmann::ordered_json(*st->leader) : nlohmann::ordered_json(nullptr);
  const sim::Progress& p = st->progress;
  nlohmann::ordered_json progress = {{"scenario", scenario_.name},
                                     {"rings_passed", p.rings_passed},
                                     {"distance_m", std::round(st->distance_m * 100) / 100},
                                     {"walls", p.walls.size() / 3},
                                     {"collisions", p.collisions},
                                     {"finished", st->finished}};
  if (scenario_.kind == sim::ScenarioKind::figure_of_eight)
    progress["next_ring"] =
        scenario_.rings[static_cast<std::size_t>(scenario_.path[p.next_ring])].id;
  j["progress"] = progress;
  std::string text = j.dump();
  text.pop_back();  // the closing brace: each session appends ,"you":{...}}
  text += ",\"you\":";
  st->common_json = std::move(text);
  std::lock_guard lock(state_mutex_);
  state_ = std::move(st);
}

void LiveRun::loop() {
  const sim::ArenaConfig a = config_.run.arena;
  sim::Arena arena(scenario_, agg::make_aggregator(config_.run.aggregator, config_.run.params), a,
                   recorder_.get());
  sim::Crowd crowd(bot_kinds_, a.seed, 0);
  const auto publish_every = std::max<std::int64_t>(
      1, std::llround(1.0 / (config_.server.state_hz * config_.run.arena.dt_s)));
  std::vector<Input> batch;
  batch.reserve(4096);
  const auto start = Clock::now();
  const auto dt = std::chrono::duration<double>(config_.run.arena.dt_s);
  for (std::int64_t k = 0; !stop_.load(std::memory_order_relaxed); ++k) {
    const auto due = start + std::chrono::duration_cast<Clock::duration>(k * dt);
    const auto now = Clock::now();
    bool late = false;
    if (now < due)
      std::this_thread::sleep_until(due);
    else
      late = now - due > std::chrono::milliseconds(1);
    {
      std::lock_guard lock(inputs_mutex_);
      batch.swap(inputs_);
    }
    for (const Input& in : batch) {
      if (in.leave) {
        arena.member_left(in.member);
        last_votes_.erase(in.member);
      } else {
        arena.submit_vote(in.member, in.action);
        last_votes_[in.member] = in.action;
      }
    }
    if (!arena.finished()) {
      crowd.poll(arena);
      arena.step();
    }
    const auto done = Clock::now();
    {
      std::lock_guard lock(state_mutex_);
      for (const Input& in : batch)
        if (!in.leave)
          latency_.add(std::chrono::duration<double, std::micro>(done - in.arrived).count());
      ++steps_;
      late_steps_ += late ? 1 : 0;
    }
    batch.clear();
    t_.store(arena.time_s(), std::memory_order_relaxed);
    if (k % publish_every == 0) publish(arena);
  }
  publish(arena);
  if (store_ != nullptr) {
    // Workers still connected when the run ends leave with it.
    std::lock_guard lock(inputs_mutex_);
    for (auto& [id, b] : buckets_)
      if (b.connected) store_->worker_left(run_id_, id, arena.time_s());
  }
  if (store_ != nullptr)
    store_->end_run(run_id_, arena.time_s(), arena.finished() ? "goal" : "stopped");
}

}  // namespace crowddrone::server
