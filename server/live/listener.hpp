// The network front end: HTTP, the worker WebSocket at /ws and the MJPEG
// stream at /stream.mjpg, on one io_context with `server.threads` threads.
// All of Boost.Beast lives in server/live/*.cpp behind this plain interface.
#pragma once

#include <boost/asio/any_io_executor.hpp>
#include <memory>

#include "server/live/config.hpp"
#include "server/live/counters.hpp"
#include "server/live/live_run.hpp"
#include "server/live/router.hpp"
#include "server/live/video.hpp"
#include "server/study/lobby.hpp"

namespace crowddrone::server {

class Listener {
 public:
  /// Binds and listens (throws std::runtime_error naming the address when it
  /// cannot). `config.server.max_connections` is taken as given: the caller
  /// clamps it to the descriptors it has.
  /// `lobby` is the study's (null in demo mode).
  Listener(const Config& config, LiveRun& run, FrameHub& frames, const Router& router,
           ServerCounters& counters, study::Lobby* lobby = nullptr);
  ~Listener();
  Listener(const Listener&) = delete;
  Listener& operator=(const Listener&) = delete;
  unsigned short port() const;
  /// The io_context's executor, for other coroutines of the process (the
  /// recruiting loop) to run beside the sessions.
  boost::asio::any_io_executor executor();
  /// Serves until stop() or, when `handle_signals`, SIGINT/SIGTERM.
  void run(bool handle_signals);
  void stop();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace crowddrone::server
