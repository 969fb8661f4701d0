// The admin's door: the bearer token, compared in constant time, and a count
// of failures per client address. A failure is a wrong token: past
// max_failures of them within window_s, every request from that address is
// refused (429) until the window has passed, without looking at the token,
// so that guessing it from one address costs the window per max_failures
// tries. A request without any token (no Authorization header, another
// scheme, an empty one; a socket's auth message with an empty token) is
// refused (401) but is no failure: it guesses nothing, and any page the
// admin's browser visits can send such requests, which would otherwise lock
// the admin's own address out.
//
// Workload: a few dashboards; a flood of wrong tokens from many addresses is
// bounded by max_addresses (the oldest entries go first).
#pragma once

#include <cstddef>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <unordered_map>

#include "server/live/admin_feed.hpp"

namespace crowddrone::server::admin {

class Gate {
 public:
  struct Limits {
    int max_failures = 10;
    double window_s = 60;
    std::size_t max_addresses = 4096;
  };
  /// `token` must not be empty.
  Gate(std::string token, Limits limits);

  /// Checks `presented` (the token itself) from `address` at `now` (seconds).
  /// An empty one is `wrong` whatever the address's count, and not counted.
  AdminAuth check(std::string_view presented, const std::string& address, double now);
  /// The token of an Authorization header ("Bearer T"), or nullopt.
  static std::optional<std::string_view> bearer(std::string_view header);
  /// Seconds until `address` may try again (0 when it may now).
  double retry_after_s(const std::string& address, double now) const;

  std::uint64_t failures() const;  ///< in all, since start

 private:
  struct Entry {
    double window_start = 0;
    int failures = 0;
  };
  void prune(double now);  // under mutex_

  const std::string token_;
  const Limits limits_;
  mutable std::mutex mutex_;
  std::unordered_map<std::string, Entry> entries_;
  std::uint64_t failures_ = 0;
};

}  // namespace crowddrone::server::admin
