// The study's own HITs as MTurk counts them, for the lobby's checks of who
// may arrive (study::Lobby::set_hits): every poll_s, the database's HITs that
// can still have an assignment being worked on (not past their expiry plus an
// assignment's duration), those created on the client's endpoint each with
// MTurk's counts of pending and completed assignments from a GetHIT.
//
// Workload: one coroutine on the server's io_context; a read of `hits` and a
// GetHIT per such HIT each wake (a handful: the recruiter keeps at most
// mturk.max_open_hits open). It never blocks a thread and survives API
// errors: a HIT whose GetHIT failed is reported without counts (the lobby
// keeps the last ones), and the next wake tries again.
//
// Without a client (no credentials), it reports the database's HITs without
// counts: visits are still checked against them, but not against MTurk's
// counts, which cannot be read.
#pragma once

#include <spdlog/logger.h>

#include <atomic>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "server/mturk/client.hpp"
#include "server/store/mturk_log.hpp"

namespace crowddrone::server::mturk {

/// One of the database's HITs and what MTurk said of it at the last wake.
struct WatchedHit {
  std::string hit, endpoint;
  double open_until = 0;      ///< unix s: its expiry (ours, or as created) plus duration_s
  std::optional<Hit> counts;  ///< GetHIT's answer; none without a client or when it failed
};

/// The HITs of `hits` that may still have an assignment being worked on at
/// `now`: those whose expiry (expired_at, else expires_at) plus `duration_s`
/// is after `now` (pure: tested without sockets).
std::vector<WatchedHit> open_hits(const std::vector<StoredHit>& hits, double duration_s,
                                  double now);

class HitWatch {
 public:
  /// `report` gets every wake's HITs and the unix time the wake began (on
  /// the executor's thread). `client` may be null (no counts); it and the
  /// database must outlive the watch.
  HitWatch(Client* client, std::filesystem::path db, double duration_s, double poll_s,
           std::function<void(const std::vector<WatchedHit>&, double)> report, spdlog::logger& log);
  ~HitWatch();
  void start(const net::any_io_executor& executor);
  /// Ends the loop at its next wake (the executor's io_context must still exist).
  void stop();

 private:
  struct State;
  std::shared_ptr<State> state_;
};

}  // namespace crowddrone::server::mturk
