// Who is connected (registry.hpp), the clock that ticks the dashboard and the
// lobby (base/clock.hpp), and the calls that run off the io threads
// (off_io.hpp): each with real threads, no sockets.
#include <pthread.h>

#include <atomic>
#include <boost/asio/co_spawn.hpp>
#include <boost/asio/detached.hpp>
#include <boost/asio/executor_work_guard.hpp>
#include <catch2/catch.hpp>
#include <chrono>
#include <future>
#include <memory>
#include <mutex>
#include <stdexcept>
#include <thread>

#include "server/base/clock.hpp"
#include "server/live/off_io.hpp"
#include "server/live/registry.hpp"
#include "tests/support/eventually.hpp"

using namespace crowddrone::server;
using namespace std::chrono_literals;
namespace net = boost::asio;

namespace {

// A session as the registries hold one: it joins when made and leaves in its
// destructor, as the worker and dashboard sessions do.
struct Session {
  Session(Registry<Session>& r, int i) : registry(r), id(i) {}
  ~Session() { registry.leave(this); }
  Registry<Session>& registry;
  int id;
};

std::shared_ptr<Session> joined(Registry<Session>& r, int id) {
  auto s = std::make_shared<Session>(r, id);
  r.join(s);
  return s;
}

std::string thread_name() {
  char name[16] = {};
  pthread_getname_np(pthread_self(), name, sizeof name);
  return name;
}

}  // namespace

TEST_CASE("a session leaves the registry when it is destroyed, whatever ended it", "[live]") {
  Registry<Session> r;
  auto a = joined(r, 1);
  auto b = joined(r, 2);
  CHECK(r.size() == 2);
  b.reset();  // gone: its entry with it, not at the next join
  CHECK(r.size() == 1);
  std::vector<int> seen;
  r.for_each([&](Session& s) { seen.push_back(s.id); });
  CHECK(seen == std::vector<int>{1});
  a.reset();
  CHECK(r.size() == 0);
}

TEST_CASE("for_each calls back outside the lock: a callback may join, and the last owner may go",
          "[live]") {
  Registry<Session> r;
  auto a = joined(r, 1);
  std::shared_ptr<Session> c;
  std::weak_ptr<Session> weak = a;
  r.for_each([&](Session&) {
    c = joined(r, 3);  // would deadlock under the registry's lock
    a.reset();         // the visit's copy keeps it alive until the visit ends
    CHECK_FALSE(weak.expired());
  });
  CHECK(weak.expired());  // the copy gone: the session left
  CHECK(r.size() == 1);
}

TEST_CASE("many threads join, visit and leave at once", "[live]") {
  Registry<Session> r;
  std::vector<std::thread> threads;
  std::atomic<int> visits{0};
  for (int t = 0; t < 4; ++t)
    threads.emplace_back([&, t] {
      for (int i = 0; i < 2000; ++i) {
        auto s = joined(r, t * 10000 + i);
        r.for_each([&](Session&) { visits.fetch_add(1); });
      }
    });
  for (auto& t : threads) t.join();
  CHECK(r.size() == 0);
  CHECK(visits.load() >= 8000);  // each visit saw at least its own session
}

TEST_CASE("a name's claim: taken back only with its token, anew once it lapsed", "[live]") {
  WorkerRegistry r;
  const auto token_for = [](std::int64_t expires) { return "t" + std::to_string(expires); };
  const auto equal = [](const std::string& a, const std::string& b) { return a == b; };
  const std::shared_ptr<WorkerHandle> first, second;  // no session needed to hold a claim
  auto c1 = r.claim("W1", "", first, 1000, 60, token_for, equal);
  REQUIRE(c1);
  CHECK(c1->token == "t1060");
  CHECK(c1->taken_from == nullptr);
  // The holder is gone (a null holder) but the token lives: only it takes the name.
  CHECK_FALSE(r.claim("W1", "wrong", second, 1010, 60, token_for, equal));
  auto c2 = r.claim("W1", "t1060", second, 1010, 60, token_for, equal);
  REQUIRE(c2);
  CHECK(c2->token == "t1060");
  // Past the token's expiry, with no holder: claimed anew, with a new token.
  auto c3 = r.claim("W1", "", first, 2000, 60, token_for, equal);
  REQUIRE(c3);
  CHECK(c3->token == "t2060");
  r.ban("W2");
  CHECK(r.banned("W2"));
  CHECK_FALSE(r.banned("W1"));
}

TEST_CASE("the clock ticks on its own thread, goes on after a tick throws, and stops at once",
          "[live]") {
  std::atomic<int> ticks{0};
  std::mutex mutex;
  std::string name;
  Clock clock("crowddrone-test", "the test's clock", 20ms, [&] {
    if (ticks.fetch_add(1) == 0) {
      std::lock_guard lock(mutex);
      name = thread_name();
    }
    if (ticks.load() == 2) throw std::runtime_error("a tick that fails");
  });
  clock.start();
  REQUIRE(crowddrone::test::eventually([&] { return clock.ticks() >= 5; }, 5s));
  {
    std::lock_guard lock(mutex);
    CHECK(name == "crowddrone-test");
  }
  // A long period: stop() cancels the wait rather than sleeping it out.
  Clock slow("crowddrone-slow", "the slow clock", std::chrono::hours(1), [] {});
  slow.start();
  REQUIRE(crowddrone::test::eventually([&] { return slow.ticks() == 1; }, 5s));
  const auto before = std::chrono::steady_clock::now();
  slow.stop();
  CHECK(std::chrono::steady_clock::now() - before < 2s);
  clock.stop();
  const auto stopped_at = clock.ticks();
  std::this_thread::sleep_for(60ms);  // three periods: none may come
  CHECK(clock.ticks() == stopped_at);
}

TEST_CASE("a clock stops whenever its stop meets its timer", "[live]") {
  // A timer that has just expired has its handler queued as a success: a
  // stop that only cancelled the timer lost to it now and then (1 in about a
  // hundred of the dashboard's 250 ms clock), the handler armed the timer
  // again and the serve process never ended. With a 1 ms period every stop
  // meets a timer about to expire.
  int stopped_in_time = 0;
  for (int i = 0; i < 400; ++i) {
    auto* clock = new Clock("crowddrone-race", "the racing clock", 1ms, [] {});
    clock->start();
    std::this_thread::sleep_for(std::chrono::microseconds(i * 37 % 2000));
    auto stopped = std::make_shared<std::atomic<bool>>(false);
    std::thread([clock, stopped] {
      clock->stop();
      stopped->store(true);
    }).detach();
    if (!crowddrone::test::eventually([&] { return stopped->load(); }, 5s)) {
      FAIL("stop() did not return within 5 s (stop " << i << ")");  // the clock is left
    }
    delete clock;
    ++stopped_in_time;
  }
  CHECK(stopped_in_time == 400);
}

TEST_CASE("a blocking call runs on its own thread and the caller resumes on its executor",
          "[live]") {
  net::io_context io, blocking;
  auto io_work = net::make_work_guard(io);
  auto blocking_work = net::make_work_guard(blocking);
  std::thread io_thread([&] {
    pthread_setname_np(pthread_self(), "test-io");
    io.run();
  });
  std::thread blocking_thread([&] {
    pthread_setname_np(pthread_self(), "test-blocking");
    blocking.run();
  });
  std::promise<std::pair<std::string, std::string>> where;
  std::promise<std::string> failure;
  net::co_spawn(
      io,
      [&]() -> net::awaitable<void> {
        const std::string ran = co_await off_io(&blocking, [] { return thread_name(); });
        where.set_value({ran, thread_name()});
        try {
          co_await off_io(&blocking, []() -> int { throw std::runtime_error("the read failed"); });
          failure.set_value("nothing thrown");
        } catch (const std::runtime_error& e) {
          failure.set_value(e.what() + std::string(" on ") + thread_name());
        }
      },
      net::detached);
  auto w = where.get_future();
  auto f = failure.get_future();
  REQUIRE(w.wait_for(5s) == std::future_status::ready);
  REQUIRE(f.wait_for(5s) == std::future_status::ready);
  const auto [ran, resumed] = w.get();
  CHECK(ran == "test-blocking");
  CHECK(resumed == "test-io");
  CHECK(f.get() == "the read failed on test-io");
  io_work.reset();
  blocking_work.reset();
  io_thread.join();
  blocking_thread.join();
}
