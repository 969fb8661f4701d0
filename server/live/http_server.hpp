// The network front end: HTTP, the worker WebSocket at /ws and the MJPEG
// stream at /stream.mjpg, on one io_context with `server.threads` threads.
// All of Boost.Beast lives in http_server.cpp behind this plain interface.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>

#include "server/live/config.hpp"
#include "server/live/live_run.hpp"
#include "server/live/router.hpp"
#include "server/live/video.hpp"

namespace crowddrone::server {

struct ServerCounters {
  std::atomic<std::int64_t> connections{0};      ///< open now
  std::atomic<std::uint64_t> refused{0};         ///< over the connection limit
  std::atomic<std::uint64_t> bad_messages{0};    ///< invalid JSON, unknown type, bad vote
  std::atomic<std::uint64_t> oversized{0};       ///< WebSocket frames over the limit (1009)
  std::atomic<std::uint64_t> timeouts{0};        ///< requests too slow to arrive
  std::atomic<std::uint64_t> ws_sessions{0};     ///< WebSocket workers open now
  std::atomic<std::uint64_t> frames_sent{0};     ///< MJPEG frames written
  std::atomic<std::uint64_t> frames_skipped{0};  ///< dropped for slow viewers
};

class HttpServer {
 public:
  /// Binds and listens (throws std::runtime_error naming the address when it cannot).
  HttpServer(const Config& config, LiveRun& run, FrameHub& frames, const Router& router,
             ServerCounters& counters);
  ~HttpServer();
  unsigned short port() const;
  /// Serves until stop() or, when `handle_signals`, SIGINT/SIGTERM.
  void run(bool handle_signals);
  void stop();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace crowddrone::server
