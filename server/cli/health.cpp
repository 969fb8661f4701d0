#include "server/cli/health.hpp"

#include <algorithm>
#include <nlohmann/json.hpp>
#include <vector>

#include "server/admin/dashboard.hpp"
#include "server/live/listener.hpp"
#include "server/mturk/recruiter.hpp"
#include "server/study/lobby.hpp"

namespace crowddrone::server {

std::string health_json(const HealthSources& s) {
  const LiveRun::Stats rs = s.run.stats();
  const StoreStats ss = s.store.stats();
  // The video's lag as the pages see it: over the workers' last 10-s
  // windows, the median of their medians and the largest 95th percentile.
  std::vector<double> lag_p50;
  double lag_p95 = 0;
  if (s.http != nullptr)
    for (const WorkerInfo& w : s.http->workers())
      if (w.video_lag_p50_ms >= 0) {
        lag_p50.push_back(w.video_lag_p50_ms);
        lag_p95 = std::max(lag_p95, w.video_lag_p95_ms);
      }
  std::sort(lag_p50.begin(), lag_p50.end());
  nlohmann::ordered_json lag = {
      {"reporting", lag_p50.size()},
      {"p50", lag_p50.empty() ? nlohmann::ordered_json(nullptr)
                              : nlohmann::ordered_json(lag_p50[lag_p50.size() / 2])},
      {"p95", lag_p50.empty() ? nlohmann::ordered_json(nullptr) : nlohmann::ordered_json(lag_p95)}};
  // The WebRTC sender's counts (null with MJPEG alone).
  nlohmann::ordered_json webrtc = nullptr;
  if (const auto w = s.video.webrtc())
    webrtc = {{"frames", w->frames},
              {"keyframes", w->keyframes},
              {"keyframe_requests", w->keyframe_requests},
              {"packets", w->packets},
              {"bytes", w->bytes},
              {"send_errors", w->send_errors},
              {"last_encode_ms", w->last_encode_ms}};
  // "degraded" while the store cannot write, and for good once a row is lost.
  const bool degraded = ss.degraded || ss.rows_dropped > 0;
  nlohmann::ordered_json j = {
      {"status", degraded ? "degraded" : "ok"},
      {"mode", s.studying ? "study" : "demo"},
      {"run", s.run.run_id()},
      {"t", s.run.time_s()},
      {"scenario", s.run.scenario().name},
      {"aggregator", s.config.run.aggregator},
      {"connections", s.counters.connections.load()},
      {"workers", s.counters.ws_sessions.load()},
      {"members", {{"connected", rs.humans_connected}, {"tracked", rs.members_tracked}}},
      {"viewers", s.frames.viewers()},
      {"votes", {{"accepted", rs.votes_accepted}, {"rejected", rs.votes_rejected}}},
      {"latency_us",
       {{"p50", rs.latency_p50_us}, {"p99", rs.latency_p99_us}, {"samples", rs.latency_samples}}},
      {"control_loop", {{"steps", rs.steps}, {"late_steps", rs.late_steps}}},
      {"video",
       {{"frames", s.frames.frames()},
        {"last_frame_ms", s.video.last_frame_ms()},
        {"sent", s.counters.frames_sent.load()},
        {"skipped", s.counters.frames_skipped.load()},
        {"idle", s.video.idle()},
        {"viewers_by_level", s.frames.viewers_by_level()},
        {"stalled", s.counters.viewers_stalled.load()},
        {"level_changes", s.counters.video_level_changes.load()},
        {"congestion", s.config.server.video_congestion},
        {"lag_ms", std::move(lag)},
        {"vote_to_frame_ms",
         {{"p50", rs.frame_p50_ms},
          {"p95", rs.frame_p95_ms},
          {"p99", rs.frame_p99_ms},
          {"samples", rs.frame_samples}}},
        {"transport", s.config.video.transport},
        {"webrtc", webrtc},
        {"error", s.video.error()}}},
      {"store",
       {{"degraded", ss.degraded},
        {"error_now", ss.error_now},
        {"rows_queued", ss.rows_queued},
        {"rows_written", ss.rows_written},
        {"rows_dropped", ss.rows_dropped},
        {"rows_lost", ss.rows_lost},
        {"rows_refused", ss.rows_refused},
        {"rows_over_limit", ss.rows_over_limit},
        {"rows_given_up", ss.rows_given_up},
        {"drop_reason", ss.drop_reason},
        {"files_recreated", ss.files_recreated},
        {"pending", ss.pending},
        {"failed_commits", ss.failed_commits},
        {"last_error", ss.last_error}}},
      {"bad_messages", s.counters.bad_messages.load()},
      {"oversized_frames", s.counters.oversized.load()},
      {"timeouts", s.counters.timeouts.load()},
      {"refused", s.counters.refused.load()},
      {"accept_errors", s.counters.accept_errors.load()},
      {"replies_dropped", s.counters.replies_dropped.load()},
      {"bad_requests", s.counters.bad_requests.load()},
      {"messages_dropped", s.counters.messages_dropped.load()},
      {"closed_for_bad_messages", s.counters.closed_bad.load()},
      {"tls_failures", s.counters.tls_failures.load()}};
  if (s.http != nullptr) {
    // Each kind's budget: open now, its limit, and refusals since start.
    const AddressBook& book = s.http->book();
    nlohmann::ordered_json limits;
    const auto kind = [&](ConnectionKind k, int budget) {
      limits[to_string(k)] = {
          {"open", book.open(k)}, {"budget", budget}, {"refused", book.refused(k)}};
    };
    kind(ConnectionKind::http, book.caps().max_http);
    kind(ConnectionKind::worker, book.caps().max_workers);
    kind(ConnectionKind::viewer, book.caps().max_viewers);
    kind(ConnectionKind::admin, book.caps().max_admins);
    limits["members_refused"] = book.members_refused();
    j["limits"] = std::move(limits);
  }
  if (s.dashboard != nullptr)
    j["admin"] = {{"dashboards", s.http->admins()},
                  {"auth_failures", s.dashboard->auth_failures()}};
  if (s.lobby != nullptr) {
    const study::Lobby::Stats ls = s.lobby->stats();
    j["study"] = {{"flight", ls.flight}, {"run_index", ls.run_index}, {"runs", ls.runs},
                  {"run", ls.run},       {"bots", ls.bots},           {"assignments", ls.phases}};
  }
  if (s.recruiter != nullptr) {
    const mturk::Recruiter::Stats r = s.recruiter->stats();
    j["recruit"] = {
        {"hits_posted", r.hits_posted},     {"hits_open", r.hits_open},
        {"hits_expired", r.hits_expired},   {"assignments_posted", r.assignments_posted},
        {"committed_usd", r.committed_usd}, {"budget_usd", s.config.mturk.budget_usd},
        {"last_error", r.last_error}};
  }
  return j.dump();
}

}  // namespace crowddrone::server
