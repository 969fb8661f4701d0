// What the listener hands every connection, and the four kinds of session
// (Boost.Beast, C++20 coroutines on one strand per connection):
//   http_session.cpp    reads requests; routes them, or hands the stream on
//   worker_session.cpp  the worker WebSocket (/ws) and the state broadcast
//   admin_session.cpp   a dashboard's WebSocket (/ws/admin)
//   viewer.cpp          one MJPEG viewer (/stream.mjpg)
// Internal to server/live/: only the listener and the sessions include it.
#pragma once

#include <boost/asio/awaitable.hpp>
#include <boost/asio/co_spawn.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <exception>
#include <functional>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <vector>

#include "server/live/admin_feed.hpp"
#include "server/live/listener.hpp"

#include "server/live/config.hpp"
#include "server/live/counters.hpp"
#include "server/live/live_run.hpp"
#include "server/live/router.hpp"
#include "server/live/video.hpp"
#include "server/study/lobby.hpp"

namespace crowddrone::server {

namespace net = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;

class WorkerSession;
class AdminSession;

/// Every open worker session, for the state broadcast; and the demo's bans.
struct WorkerRegistry {
  std::mutex mutex;
  std::vector<std::weak_ptr<WorkerSession>> sessions;
  std::set<std::string> banned;  ///< workerIds refused (demo; a study bans in its lobby)
};

/// Every authorized dashboard, for Listener::publish_admin.
struct AdminRegistry {
  std::mutex mutex;
  std::vector<std::weak_ptr<AdminSession>> sessions;
};

/// Shared by every session of one server; outlives them all.
struct SessionContext {
  const Config& config;
  LiveRun& run;
  FrameHub& frames;
  const Router& router;
  ServerCounters& counters;
  study::Lobby* lobby;  ///< the study's; null in demo mode
  WorkerRegistry workers;
  AdminRegistry admins;
  AdminFeed* admin = nullptr;  ///< the dashboard; null: /ws/admin is 404
};

using Request = http::request<http::string_body>;

/// Serves HTTP requests on `stream` until it closes, upgrading to a worker
/// or viewer session when asked.
net::awaitable<void> serve_http(SessionContext& ctx, beast::tcp_stream stream);
/// The WebSocket of one worker, from its upgrade request.
net::awaitable<void> serve_worker(SessionContext& ctx, beast::tcp_stream stream, Request req);
/// A dashboard's WebSocket: the token first, then the live view (pushed).
net::awaitable<void> serve_admin(SessionContext& ctx, beast::tcp_stream stream, Request req,
                                 std::string address);
/// The WorkerInfo of every open worker session.
std::vector<WorkerInfo> worker_infos(SessionContext& ctx);
/// Closes the worker sessions for which `match` is true, with `message`.
int close_workers(SessionContext& ctx, const std::function<bool(const WorkerInfo&)>& match,
                  const std::string& message);
/// Queues `message` on every dashboard.
void publish_to_admins(SessionContext& ctx, const std::shared_ptr<const std::string>& message);
/// One MJPEG viewer.
net::awaitable<void> serve_viewer(SessionContext& ctx, beast::tcp_stream stream);
/// Sends every worker the state at server.state_hz (runs forever).
net::awaitable<void> broadcast_state(SessionContext& ctx);

/// Whether a network error is the ordinary end of a connection (closed,
/// reset, timed out, cancelled) rather than something worth a warning.
bool is_ordinary_close(const boost::system::error_code& ec);

/// A co_spawn completion handler that logs an escaped exception with `what`.
struct LogCompletion {
  const char* what;
  void operator()(const std::exception_ptr& e) const;
};

}  // namespace crowddrone::server
