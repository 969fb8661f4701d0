// Inside the dashboard (dashboard.cpp, dashboard_http.cpp,
// dashboard_controls.cpp): the clock, JSON answers, and reading numbers and
// strings from outside.
#pragma once

#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>

#include "server/admin/dashboard.hpp"

namespace crowddrone::server::admin::detail {

using nlohmann::json;

constexpr std::string_view api_prefix = "/api/admin/";

inline double steady_s() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

inline double round_to(double x, double step) { return std::round(x / step) * step; }

// Text that came from outside (a workerId, a reason) may not be UTF-8: it is
// sent with U+FFFD in its place, never as an exception.
inline std::string dump(const json& j) {
  return j.dump(-1, ' ', false, json::error_handler_t::replace);
}

inline HttpResponse json_response(int status, const json& body) {
  HttpResponse r;
  r.status = status;
  r.content_type = "application/json";
  r.body = dump(body);
  return r;
}

inline HttpResponse failure(int status, const std::string& error) {
  return json_response(status, {{"ok", false}, {"error", error}});
}

inline std::optional<std::int64_t> parse_int(std::string_view text) {
  std::int64_t v = 0;
  const auto r = std::from_chars(text.data(), text.data() + text.size(), v);
  if (r.ec != std::errc() || r.ptr != text.data() + text.size()) return std::nullopt;
  return v;
}

// A string field of a control's body: nullopt when absent or not a string.
inline std::optional<std::string> text_field(const json& body, const char* key) {
  const auto it = body.find(key);
  if (it == body.end() || !it->is_string()) return std::nullopt;
  return it->get<std::string>();
}

/// Whether `action` names a control (POST /api/admin/<action>; dashboard_controls.cpp).
bool is_control(std::string_view action);

}  // namespace crowddrone::server::admin::detail
