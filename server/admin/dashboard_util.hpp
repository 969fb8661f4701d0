// Inside the dashboard (dashboard.cpp, dashboard_http.cpp,
// dashboard_controls.cpp): what more than one of them needs, the clock, JSON
// text from outside, and which actions are controls.
#pragma once

#include <chrono>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>

#include "server/admin/dashboard.hpp"

namespace crowddrone::server::admin::detail {

using nlohmann::json;

inline double steady_s() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

// Text that came from outside (a workerId, a reason) may not be UTF-8: it is
// sent with U+FFFD in its place, never as an exception.
inline std::string dump(const json& j) {
  return j.dump(-1, ' ', false, json::error_handler_t::replace);
}

/// Whether `action` names a control (POST /api/admin/<action>; dashboard_controls.cpp).
bool is_control(std::string_view action);

}  // namespace crowddrone::server::admin::detail
