#include "server/admin/gate.hpp"

#include <algorithm>
#include <stdexcept>

#include "server/live/guard.hpp"
#include "server/study/token.hpp"

namespace crowddrone::server::admin {

Gate::Gate(std::string token, Limits limits) : token_(std::move(token)), limits_(limits) {
  if (token_.empty()) throw std::invalid_argument("the admin token must not be empty");
}

std::optional<std::string_view> Gate::bearer(std::string_view header) {
  constexpr std::string_view scheme = "Bearer ";
  if (!header.starts_with(scheme)) return std::nullopt;
  return header.substr(scheme.size());
}

AdminAuth Gate::check(std::string_view presented, const std::string& client, double now) {
  // No token is no guess (gate.hpp): refused, and neither counted nor limited.
  if (presented.empty()) return AdminAuth::wrong;
  // Counted per client as the connection caps count (an IPv6 /64 is one).
  const std::string address = address_group(client);
  std::lock_guard lock(mutex_);
  auto it = entries_.find(address);
  if (it != entries_.end() && now - it->second.window_start >= limits_.window_s) {
    entries_.erase(it);
    it = entries_.end();
  }
  if (it != entries_.end() && it->second.failures >= limits_.max_failures)
    return AdminAuth::limited;
  if (study::constant_time_equal(presented, token_)) return AdminAuth::ok;
  ++failures_;
  if (it == entries_.end()) {
    if (entries_.size() >= limits_.max_addresses) prune(now);
    it = entries_.emplace(address, Entry{now, 0}).first;
  }
  ++it->second.failures;
  return AdminAuth::wrong;
}

double Gate::retry_after_s(const std::string& address, double now) const {
  std::lock_guard lock(mutex_);
  const auto it = entries_.find(address_group(address));
  if (it == entries_.end() || it->second.failures < limits_.max_failures) return 0;
  return std::max(0.0, it->second.window_start + limits_.window_s - now);
}

std::uint64_t Gate::failures() const {
  std::lock_guard lock(mutex_);
  return failures_;
}

void Gate::prune(double now) {
  std::erase_if(entries_,
                [&](const auto& e) { return now - e.second.window_start >= limits_.window_s; });
  if (entries_.size() < limits_.max_addresses) return;
  // Still full: the oldest window goes.
  const auto oldest = std::min_element(
      entries_.begin(), entries_.end(),
      [](const auto& a, const auto& b) { return a.second.window_start < b.second.window_start; });
  entries_.erase(oldest);
}

}  // namespace crowddrone::server::admin
