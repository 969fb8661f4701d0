// HTTP routing without sockets: a request's method and target in, a response
// out, so that tests call it directly (as Crow's handle_full). The socket
// side (http_session.cpp) only converts to and from Beast.
//
// Routes: GET / (worker page), static files from the static directory (never
// outside it), GET /api/health, GET /api/state, and POST /api/admin/* behind
// the admin's bearer token (401 without it, compared in constant time). /ws
// and /stream.mjpg are taken by the socket side (http_session.cpp) before routing.
#pragma once

#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace crowddrone::server {

struct HttpRequest {
  std::string method;
  std::string target;         ///< as sent: path and query
  std::string authorization;  ///< the Authorization header, if any
  std::string body;
};

struct HttpResponse {
  int status = 200;
  std::string content_type = "text/plain; charset=utf-8";
  std::string body;
  std::vector<std::pair<std::string, std::string>> headers;
};

/// The file under `root` that `target` names, or nullopt when it names none
/// or would leave root (`..` in any spelling, backslashes, NUL, bad escapes).
std::optional<std::filesystem::path> resolve_static(const std::filesystem::path& root,
                                                    std::string_view target);

/// The value of the query parameter `name` in `target`, percent-decoded ('+'
/// is a space), or "" when absent, badly escaped, or longer than `max_bytes`.
std::string query_param(std::string_view target, std::string_view name,
                        std::size_t max_bytes = 256);

/// The worker a page names in its URL (?workerId=..., as MTurk passes it), or
/// "" for an anonymous visitor (none given, empty, or longer than 64 bytes).
std::string worker_id_from_target(std::string_view target);

/// Content-Type by extension; application/octet-stream for unknown ones.
std::string_view mime_type(const std::filesystem::path& file);

class Router {
 public:
  Router(std::filesystem::path static_dir, std::function<std::string()> health_json,
         std::function<std::string()> state_json);
  /// Serves POST /api/admin/<action> with `handler(action, request)` to
  /// requests bearing `token` (never empty).
  using AdminHandler = std::function<HttpResponse(std::string_view action, const HttpRequest&)>;
  void set_admin(std::string token, AdminHandler handler);
  HttpResponse handle(const HttpRequest& request) const;

 private:
  std::filesystem::path root_;
  std::function<std::string()> health_, state_;
  std::string admin_token_;
  AdminHandler admin_;
};

}  // namespace crowddrone::server
