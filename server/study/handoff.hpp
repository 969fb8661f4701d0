// Hand-off codes: a page inside MTurk's frame opens the same assignment in a
// window of its own (where the tab's title and notifications can alert the
// worker). The frame asks for a code; the new window brings it in its URL's
// fragment (never sent to any server but ours, over the socket) and is let in
// as the assignment's page, with a token of its own. A code is random, bound
// to one assignment, used once and lives handoff_ttl_s: a link copied out of
// the window is no use to anyone later.
#pragma once

#include <string>
#include <unordered_map>

namespace crowddrone::server::study {

inline constexpr double handoff_ttl_s = 60;

class Handoffs {
 public:
  /// A new code for `assignment` (its earlier one, if any, no longer works).
  std::string issue(const std::string& assignment, double now);
  /// Whether `code` was issued for `assignment`, unused and unexpired; it is
  /// used up either way it is redeemed (a wrong assignment spends it too).
  bool redeem(const std::string& code, const std::string& assignment, double now);

 private:
  struct Pending {
    std::string assignment;
    double expires = 0;
  };
  void prune(double now);
  std::unordered_map<std::string, Pending> codes_;              // by code
  std::unordered_map<std::string, std::string> by_assignment_;  // its live code
};

}  // namespace crowddrone::server::study
