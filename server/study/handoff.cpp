#include "server/study/handoff.hpp"

#include "server/store/store.hpp"
#include "server/study/token.hpp"

namespace crowddrone::server::study {

std::string Handoffs::issue(const std::string& assignment, double now) {
  prune(now);
  if (const auto old = by_assignment_.find(assignment); old != by_assignment_.end())
    codes_.erase(old->second);
  std::string code = random_hex(16);
  codes_[code] = Pending{assignment, now + handoff_ttl_s};
  by_assignment_[assignment] = code;
  return code;
}

bool Handoffs::redeem(const std::string& code, const std::string& assignment, double now) {
  const auto it = codes_.find(code);
  if (it == codes_.end()) return false;
  const bool ok =
      now < it->second.expires && constant_time_equal(it->second.assignment, assignment);
  by_assignment_.erase(it->second.assignment);
  codes_.erase(it);
  return ok;
}

void Handoffs::prune(double now) {
  for (auto it = codes_.begin(); it != codes_.end();) {
    if (now < it->second.expires) {
      ++it;
      continue;
    }
    by_assignment_.erase(it->second.assignment);
    it = codes_.erase(it);
  }
}

}  // namespace crowddrone::server::study
