// What the listener hands every connection, and the three kinds of session
// (Boost.Beast, C++20 coroutines on one strand per connection):
//   http_session.cpp    reads requests; routes them, or hands the stream on
//   worker_session.cpp  the worker WebSocket (/ws) and the state broadcast
//   viewer.cpp          one MJPEG viewer (/stream.mjpg)
// Internal to server/live/: only the listener and the sessions include it.
#pragma once

#include <boost/asio/awaitable.hpp>
#include <boost/asio/co_spawn.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <exception>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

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

/// Every open worker session, for the state broadcast.
struct WorkerRegistry {
  std::mutex mutex;
  std::vector<std::weak_ptr<WorkerSession>> sessions;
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
};

using Request = http::request<http::string_body>;

/// Serves HTTP requests on `stream` until it closes, upgrading to a worker
/// or viewer session when asked.
net::awaitable<void> serve_http(SessionContext& ctx, beast::tcp_stream stream);
/// The WebSocket of one worker, from its upgrade request.
net::awaitable<void> serve_worker(SessionContext& ctx, beast::tcp_stream stream, Request req);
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
