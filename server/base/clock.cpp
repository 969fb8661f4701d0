#include "server/base/clock.hpp"

#include <pthread.h>

#include <atomic>
#include <boost/asio/executor_work_guard.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/steady_timer.hpp>
#include <thread>

#include "server/base/log.hpp"

namespace crowddrone::server {

namespace net = boost::asio;

struct Clock::Impl {
  Impl(std::string n, std::string w, std::chrono::milliseconds p, std::function<void()> t)
      : name(std::move(n)), what(std::move(w)), period(p), tick(std::move(t)), timer(ioc) {}

  void arm() {
    next += period;
    // Behind by more than a period: the missed ticks are skipped.
    if (const auto now = std::chrono::steady_clock::now(); next < now) next = now;
    timer.expires_at(next);
    timer.async_wait([this](const boost::system::error_code& ec) {
      if (ec) return;  // cancelled: stopping
      run_tick();
      arm();
    });
  }

  void run_tick() {
    try {
      tick();
    } catch (const std::exception& e) {  // never out of the thread (std::terminate)
      log().error("{} failed: {}", what, e.what());
    }
    ticks.fetch_add(1, std::memory_order_relaxed);
  }

  std::string name, what;
  std::chrono::milliseconds period;
  std::function<void()> tick;
  net::io_context ioc{1};
  net::steady_timer timer;
  std::chrono::steady_clock::time_point next;
  std::atomic<std::uint64_t> ticks{0};
  std::thread thread;
  bool stopped = false;
};

Clock::Clock(std::string thread, std::string what, std::chrono::milliseconds period,
             std::function<void()> tick)
    : impl_(std::make_unique<Impl>(std::move(thread), std::move(what), period, std::move(tick))) {}

Clock::~Clock() { stop(); }

void Clock::start() {
  Impl& s = *impl_;
  if (s.thread.joinable() || s.stopped) return;
  s.next = std::chrono::steady_clock::now();
  net::post(s.ioc, [&s] {
    s.run_tick();
    s.arm();
  });
  s.thread = std::thread([&s] {
    pthread_setname_np(pthread_self(), s.name.substr(0, 15).c_str());
    s.ioc.run();
  });
}

void Clock::stop() {
  Impl& s = *impl_;
  s.stopped = true;
  if (!s.thread.joinable()) return;
  // A running tick ends first; then run() returns, whatever is pending. (Not a
  // posted timer.cancel(): when the timer has just expired, its handler is
  // already queued as a success, runs after the cancel, and arms the timer
  // again, and run() never returns.)
  s.ioc.stop();
  s.thread.join();
}

std::uint64_t Clock::ticks() const { return impl_->ticks.load(std::memory_order_relaxed); }

}  // namespace crowddrone::server
