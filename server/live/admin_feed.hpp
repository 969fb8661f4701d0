// What the dashboard's WebSocket (/ws/admin) asks of the dashboard. The
// dashboard itself (server/admin/) implements it; the live room only carries
// its messages, so it never includes the admin room.
#pragma once

#include <memory>
#include <string>
#include <string_view>

namespace crowddrone::server {

enum class AdminAuth {
  ok,
  wrong,    ///< wrong (counted against the address) or missing (not counted)
  limited,  ///< too many wrong ones from this address lately: not even checked
};

class AdminFeed {
 public:
  virtual ~AdminFeed() = default;
  /// A dashboard's token from `address` (compared in constant time).
  virtual AdminAuth authorize(std::string_view token, const std::string& address) = 0;
  /// The whole picture for a dashboard that has just connected ("hello"),
  /// from any thread.
  virtual std::shared_ptr<const std::string> hello() = 0;
};

}  // namespace crowddrone::server
