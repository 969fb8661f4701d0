// What the listener hands every connection, and the four kinds of session
// (Boost.Beast, C++20 coroutines on one strand per connection):
//   http_session.cpp    reads requests; routes them, or hands the stream on
//   worker_session.cpp  the worker WebSocket (/ws)
//   admin_session.cpp   a dashboard's WebSocket (/ws/admin)
//   viewer.cpp          one MJPEG viewer (/stream.mjpg)
// Each session is a template over its stream, plain TCP (PlainStream) or TLS
// over it (TlsStream), instantiated for both in its own file; the registries
// (registry.hpp) hold them through a plain interface (WorkerHandle,
// AdminHandle), and broadcast.cpp sends the workers the state through it.
// Internal to server/live/: only the listener and the sessions include it.
#pragma once

#include <boost/asio/awaitable.hpp>
#include <boost/asio/co_spawn.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/ssl/ssl_stream.hpp>
#include <cstdint>
#include <exception>
#include <functional>
#include <memory>
#include <string>
#include <type_traits>
#include <vector>

#include "server/live/admin_feed.hpp"
#include "server/live/listener.hpp"
#include "server/live/off_io.hpp"
#include "server/live/registry.hpp"

#include "server/base/config.hpp"
#include "server/live/counters.hpp"
#include "server/live/guard.hpp"
#include "server/live/live_run.hpp"
#include "server/live/router.hpp"
#include "server/live/video.hpp"
#include "server/study/lobby.hpp"

namespace crowddrone::server {

namespace net = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;

using PlainStream = beast::tcp_stream;
using TlsStream = beast::ssl_stream<beast::tcp_stream>;
template <class Stream>
inline constexpr bool is_tls = std::is_same_v<Stream, TlsStream>;

/// An open worker session, as the broadcast, the dashboard and the lobby see it.
class WorkerHandle {
 public:
  virtual ~WorkerHandle() = default;
  virtual agg::MemberId member() const = 0;
  /// Whether the broadcast sends this worker the state (demo: always; study: while flying).
  virtual bool wants_state() const = 0;
  /// What the dashboard shows of this session, from any thread.
  virtual WorkerInfo info() const = 0;
  /// From any thread: the newest state (replaces an unsent one; the same
  /// buffer for every worker), the worker's own part (sent only when it
  /// differs from the last one sent), and with `ping` a WebSocket ping to
  /// measure the round trip.
  virtual void send_state(std::shared_ptr<const std::string> msg, const protocol::You& you,
                          bool ping) = 0;
  /// From any thread: a ping only (a session the state is not sent to).
  virtual void request_ping() = 0;
  /// From any thread: close, telling the page why (the demo's kick).
  virtual void close_from_outside(std::string code, std::string message) = 0;
  /// On the session's strand: the lobby's phase change, and its refusal.
  virtual void on_phase(study::Phase phase, std::string text) = 0;
  virtual void on_close(const std::string& code, const std::string& message) = 0;
};

/// A dashboard's session: `push` queues a message, from any thread.
class AdminHandle {
 public:
  virtual ~AdminHandle() = default;
  virtual void push(std::shared_ptr<const std::string> message) = 0;
};

/// Shared by every session of one server; outlives them all.
struct SessionContext {
  const Config& config;
  LiveRun& run;
  FrameHub& frames;
  const Router& router;
  ServerCounters& counters;
  study::Lobby* lobby;  ///< the study's; null in demo mode
  AddressBook& book;    ///< connection budgets and per-address caps
  /// Where plain MJPEG viewers are moved to (their own thread), so that
  /// writing video never delays a vote; null: they stay where they are.
  net::io_context* video = nullptr;
  /// Where the calls that may read the disk run (the dashboard's hello, its
  /// API and CSV export, all of which read the SQLite file): a thread of
  /// their own, never an io thread. Null: the caller's thread (tests).
  net::io_context* blocking = nullptr;
  WorkerRegistry workers;
  Registry<AdminHandle> admins;
  AdminFeed* admin = nullptr;  ///< the dashboard; null: /ws/admin is 404
};

using Request = http::request<http::string_body>;

/// Counts a connection (ServerCounters::connections) for as long as it lives.
class ConnectionGuard {
 public:
  explicit ConnectionGuard(ServerCounters& counters) : c_(counters) { c_.connections.fetch_add(1); }
  ~ConnectionGuard() { c_.connections.fetch_sub(1); }
  ConnectionGuard(const ConnectionGuard&) = delete;
  ConnectionGuard& operator=(const ConnectionGuard&) = delete;

 private:
  ServerCounters& c_;
};

/// Serves HTTP requests on `stream` (its place in the HTTP budget: `slot`;
/// the peer's address: `peer`) until it closes, upgrading to a worker,
/// dashboard or viewer session when asked.
template <class Stream>
net::awaitable<void> serve_http(SessionContext& ctx, Stream stream, AddressBook::Slot slot,
                                std::string peer);
/// The WebSocket of one worker, from its upgrade request; `client` is its address.
template <class Stream>
net::awaitable<void> serve_worker(SessionContext& ctx, Stream stream, Request req,
                                  AddressBook::Slot slot, std::string client);
/// A dashboard's WebSocket: the token first, then the live view (pushed).
template <class Stream>
net::awaitable<void> serve_admin(SessionContext& ctx, Stream stream, Request req,
                                 AddressBook::Slot slot, std::string client);
/// One MJPEG viewer.
template <class Stream>
net::awaitable<void> serve_viewer(SessionContext& ctx, Stream stream, AddressBook::Slot slot);

/// The WorkerInfo of every open worker session.
std::vector<WorkerInfo> worker_infos(SessionContext& ctx);
/// Closes the worker sessions for which `match` is true, with `message`.
int close_workers(SessionContext& ctx, const std::function<bool(const WorkerInfo&)>& match,
                  const std::string& message);
/// Queues `message` on every dashboard.
void publish_to_admins(SessionContext& ctx, const std::shared_ptr<const std::string>& message);
/// Sends every worker the state at server.state_hz (runs forever).
net::awaitable<void> broadcast_state(SessionContext& ctx);

/// Runs `f` on ctx.blocking (off_io.hpp).
template <class F>
net::awaitable<std::invoke_result_t<F&>> off_io(SessionContext& ctx, F f) {
  return off_io(ctx.blocking, std::move(f));
}

/// Whether a network error is the ordinary end of a connection (closed,
/// reset, timed out, cancelled) rather than something worth a warning.
bool is_ordinary_close(const boost::system::error_code& ec);

/// A co_spawn completion handler that logs an escaped exception with `what`.
struct LogCompletion {
  const char* what;
  void operator()(const std::exception_ptr& e) const;
};

}  // namespace crowddrone::server
