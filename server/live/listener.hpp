// The network front end: HTTP (or HTTPS, with server.tls_cert), the worker
// WebSocket at /ws, the dashboard's at /ws/admin and the MJPEG stream at
// /stream.mjpg, on one io_context with `server.threads` threads (and the
// video on a thread of its own).
// All of Boost.Beast lives in server/live/*.cpp behind this plain interface.
#pragma once

#include <boost/asio/any_io_executor.hpp>
#include <memory>
#include <string>
#include <vector>

#include "server/live/admin_feed.hpp"

#include "server/base/config.hpp"
#include "server/live/counters.hpp"
#include "server/live/guard.hpp"
#include "server/live/live_run.hpp"
#include "server/live/router.hpp"
#include "server/live/video.hpp"
#include "server/study/lobby.hpp"

namespace crowddrone::server {

/// One open worker WebSocket, as the dashboard's crowd table shows it.
struct WorkerInfo {
  bool joined = false;       ///< holds a member now (demo: always; study: while flying)
  agg::MemberId member = 0;  ///< the member it flies (or flew) as
  std::string name;          ///< the workerId ("" for an anonymous visitor)
  std::string assignment;    ///< study: the assignment ("" in the demo)
  double connected_s = 0;    ///< how long it has been open
  double latency_ms = -1;    ///< the last WebSocket ping's round trip (-1: none yet)
  /// The video's age as the page saw it, over its last 10-s window (-1: none).
  double video_lag_p50_ms = -1, video_lag_p95_ms = -1;
  double video_fps = -1;
};

class Listener {
 public:
  /// The file descriptors the caller keeps past max_connections: the store,
  /// the listener's own, and the refusals under way (which the listener keeps
  /// below this).
  static constexpr int descriptor_reserve = 64;

  /// Binds and listens (throws std::runtime_error naming the address when it
  /// cannot). `config.server.max_connections` is taken as given: the caller
  /// clamps it to the descriptors it has, less descriptor_reserve.
  /// `lobby` is the study's (null in demo mode).
  Listener(const Config& config, LiveRun& run, FrameHub& frames, const Router& router,
           ServerCounters& counters, study::Lobby* lobby = nullptr);
  ~Listener();
  Listener(const Listener&) = delete;
  Listener& operator=(const Listener&) = delete;
  unsigned short port() const;
  /// The port plain HTTP is redirected from (0: none).
  unsigned short redirect_port() const;
  /// Whether it serves HTTPS.
  bool tls() const;
  /// Reads the certificate files again (what SIGHUP does); a bad pair is
  /// logged and the certificate in use kept.
  void reload_tls();
  /// The connection budgets and per-address caps, for /api/health.
  const AddressBook& book() const;
  /// The io_context's executor, for other coroutines of the process (the
  /// recruiting loop) to run beside the sessions.
  boost::asio::any_io_executor executor();
  /// The dashboard behind /ws/admin (none: /ws/admin is 404). Set before run().
  void set_admin(AdminFeed* feed);
  /// Sends `message` to every authorized dashboard, from any thread. A
  /// dashboard that falls 64 messages behind is sent a fresh hello instead.
  void publish_admin(const std::shared_ptr<const std::string>& message);
  std::size_t admins() const;  ///< authorized dashboards connected
  /// Every open worker WebSocket, from any thread.
  std::vector<WorkerInfo> workers() const;
  /// Closes the sessions of `member` (or, with a name, of that workerId),
  /// telling the page why; the demo's kick (a study kicks through its lobby).
  /// Returns how many were closed.
  int kick(agg::MemberId member, const std::string& message);
  int kick_name(const std::string& name, const std::string& message);
  /// Refuses the workerId `name` from now on (the demo's ban, not persisted).
  void ban_name(const std::string& name);

  /// Serves until stop() or, when `handle_signals`, SIGINT/SIGTERM (and
  /// SIGHUP reloads the certificate).
  void run(bool handle_signals);
  void stop();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace crowddrone::server
