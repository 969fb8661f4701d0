// A clock of its own: one thread running an Asio io_context, on which `tick`
// runs every `period` on a steady timer (at start + k * period, so that a slow
// tick does not shift the ones after it; ticks missed while one ran are
// skipped, not run back to back). stop() stops its io_context at once rather than
// waiting out a sleep. The dashboard's live view and the lobby's timeouts and
// calls run on one each: both may read or write the SQLite file, which no io
// thread does.
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>

namespace crowddrone::server {

class Clock {
 public:
  /// `thread` names the thread (at most 15 characters); a tick that throws is
  /// logged at error level as "`what` failed: ..." and the clock goes on.
  Clock(std::string thread, std::string what, std::chrono::milliseconds period,
        std::function<void()> tick);
  ~Clock();  ///< stop()
  Clock(const Clock&) = delete;
  Clock& operator=(const Clock&) = delete;

  /// Starts the thread; the first tick is at once.
  void start();
  /// Lets a running tick finish, ends the wait and joins the thread.
  /// Idempotent; a stopped clock is not started again.
  void stop();
  /// How many ticks have run (tests).
  std::uint64_t ticks() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace crowddrone::server
