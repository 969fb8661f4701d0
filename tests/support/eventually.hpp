// Waiting for what a test means, with a deadline: polls `done` until it holds
// or `limit` has passed (a slow, sanitized build may take long: a deadline,
// not a timing). Returns whether it held.
#pragma once

#include <chrono>
#include <thread>

namespace crowddrone::test {

template <class F>
bool eventually(F&& done, std::chrono::milliseconds limit = std::chrono::seconds(10),
                std::chrono::milliseconds every = std::chrono::milliseconds(10)) {
  const auto end = std::chrono::steady_clock::now() + limit;
  while (!done()) {
    if (std::chrono::steady_clock::now() >= end) return false;
    std::this_thread::sleep_for(every);
  }
  return true;
}

}  // namespace crowddrone::test
