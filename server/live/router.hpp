// HTTP routing without sockets: a request's method and target in, a response
// out, so that tests call it directly (as Crow's handle_full). The socket
// side (http_session.cpp) only converts to and from Beast.
//
// Routes: GET / (worker page), static files from the static directory (never
// outside it), GET /api/health, GET /api/state; the dashboard's page (/admin)
// and API (/api/admin/*) go to the admin handler, which checks the token
// (server/admin/). /ws, /ws/admin and /stream.mjpg are taken by the socket
// side (http_session.cpp) before routing.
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
  std::string remote;  ///< the client's address ("" when unknown)
};

struct HttpResponse {
  int status = 200;
  std::string content_type = "text/plain; charset=utf-8";
  std::string body;
  std::vector<std::pair<std::string, std::string>> headers;
  /// A body too large to hold (a CSV export): when set, `body` is ignored and
  /// the socket side sends chunks, calling this for the next one until it
  /// returns false (after appending the last). It runs on an io thread and may
  /// throw (the connection is then closed).
  std::function<bool(std::string& chunk)> stream;
};

/// The file under `root` that `target` names, or nullopt when it names none
/// or would leave root (`..` in any spelling, backslashes, NUL, bad escapes).
std::optional<std::filesystem::path> resolve_static(const std::filesystem::path& root,
                                                    std::string_view target);

/// The value of the query parameter `name` in `target`, percent-decoded ('+'
/// is a space), or "" when absent, badly escaped, or longer than `max_bytes`.
std::string query_param(std::string_view target, std::string_view name,
                        std::size_t max_bytes = 256);

/// Where a plain-HTTP request for `target` on `host` (its Host header, maybe
/// with a port) is redirected: the same host and target over HTTPS on
/// `https_port` (no port when 443). "" when `host` is empty or not a host.
std::string https_location(std::string_view host, std::string_view target,
                           unsigned short https_port);

/// Content-Type by extension; application/octet-stream for unknown ones.
std::string_view mime_type(const std::filesystem::path& file);

class Router {
 public:
  Router(std::filesystem::path static_dir, std::function<std::string()> health_json,
         std::function<std::string()> state_json);
  /// Hands /admin (the page) and /api/admin/* to `handler`, which checks the
  /// admin's token itself. Without one, those routes are 404.
  using AdminHandler = std::function<HttpResponse(const HttpRequest&)>;
  void set_admin(AdminHandler handler);
  /// What /api/video answers: the page's video transport and where Janus is
  /// (serve sets it; {"transport":"mjpeg"} until then).
  void set_video(std::string json) { video_ = std::move(json); }
  /// Whether `path` (no query) is one the admin handler answers.
  static bool is_admin_route(std::string_view path);
  /// The Debian file a path of /js/ serves (Janus's JavaScript, adapter.js), if it is one.
  static std::optional<std::filesystem::path> packaged_script(std::string_view path);
  HttpResponse handle(const HttpRequest& request) const;

 private:
  std::filesystem::path root_;
  std::function<std::string()> health_, state_;
  AdminHandler admin_;
  std::string video_ = R"({"transport":"mjpeg"})";
};

}  // namespace crowddrone::server
