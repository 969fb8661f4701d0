#include "server/live/router.hpp"

#include <algorithm>
#include <cctype>
#include <fstream>
#include <sstream>

namespace crowddrone::server {

namespace {

int hex(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

HttpResponse text(int status, std::string body) {
  HttpResponse r;
  r.status = status;
  r.body = std::move(body);
  return r;
}

}  // namespace

std::optional<std::filesystem::path> resolve_static(const std::filesystem::path& root,
                                                    std::string_view target) {
  std::string_view path = target.substr(0, target.find_first_of("?#"));
  if (path.empty() || path[0] != '/') return std::nullopt;
  std::string decoded;
  for (std::size_t i = 0; i < path.size(); ++i) {
    if (path[i] == '%') {
      if (i + 2 >= path.size()) return std::nullopt;  // a truncated escape
      const int hi = hex(path[i + 1]), lo = hex(path[i + 2]);
      if (hi < 0 || lo < 0) return std::nullopt;
      decoded += static_cast<char>(hi * 16 + lo);
      i += 2;
    } else {
      decoded += path[i];
    }
  }
  if (decoded.find('\0') != std::string::npos || decoded.find('\\') != std::string::npos)
    return std::nullopt;
  // Every segment must be a plain name: no "..", no ".", no empty ones in the middle.
  std::filesystem::path rel;
  std::size_t start = 1;
  while (start <= decoded.size()) {
    const std::size_t end = std::min(decoded.find('/', start), decoded.size());
    const std::string seg = decoded.substr(start, end - start);
    if (seg == ".." || seg == ".") return std::nullopt;
    if (!seg.empty())
      rel /= seg;
    else if (end != decoded.size())
      return std::nullopt;  // "//"
    start = end + 1;
  }
  if (rel.empty()) rel = "index.html";
  std::error_code ec;
  const auto base = std::filesystem::canonical(root, ec);
  if (ec) return std::nullopt;
  const auto file = std::filesystem::weakly_canonical(base / rel, ec);
  if (ec) return std::nullopt;
  // Symlinks and anything else that resolves outside root are refused too.
  const auto [b, f] = std::mismatch(base.begin(), base.end(), file.begin(), file.end());
  if (b != base.end()) return std::nullopt;
  if (!std::filesystem::is_regular_file(file, ec)) return std::nullopt;
  return file;
}

std::string query_param(std::string_view target, std::string_view name, std::size_t max_bytes) {
  const std::size_t q = target.find('?');
  if (q == std::string_view::npos) return {};
  std::string_view query = target.substr(q + 1);
  query = query.substr(0, query.find('#'));
  while (!query.empty()) {
    const std::size_t amp = std::min(query.find('&'), query.size());
    const std::string_view pair = query.substr(0, amp);
    query.remove_prefix(std::min(amp + 1, query.size()));
    const std::size_t eq = pair.find('=');
    if (pair.substr(0, eq) != name) continue;
    if (eq == std::string_view::npos) return {};
    const std::string_view raw = pair.substr(eq + 1);
    std::string value;
    for (std::size_t i = 0; i < raw.size(); ++i) {
      if (raw[i] == '+') {
        value += ' ';
      } else if (raw[i] == '%') {
        if (i + 2 >= raw.size()) return {};  // a truncated escape
        const int hi = hex(raw[i + 1]), lo = hex(raw[i + 2]);
        if (hi < 0 || lo < 0) return {};
        value += static_cast<char>(hi * 16 + lo);
        i += 2;
      } else {
        value += raw[i];
      }
      if (value.size() > max_bytes) return {};
    }
    if (value.find('\0') != std::string::npos) return {};
    return value;
  }
  return {};
}

std::string https_location(std::string_view host, std::string_view target,
                           unsigned short https_port) {
  // The host without its port: "name", "1.2.3.4" or "[v6]".
  std::string_view name = host;
  if (name.starts_with('[')) {
    const std::size_t close = name.find(']');
    if (close == std::string_view::npos) return {};
    name = name.substr(0, close + 1);
  } else {
    name = name.substr(0, name.find(':'));
  }
  if (name.empty()) return {};
  for (const char c : name) {
    const bool ok = std::isalnum(static_cast<unsigned char>(c)) != 0 || c == '.' || c == '-' ||
                    c == '[' || c == ']' || c == ':';
    if (!ok) return {};
  }
  std::string out = "https://" + std::string(name);
  if (https_port != 443) out += ":" + std::to_string(https_port);
  if (target.empty() || target[0] != '/') return out + "/";
  for (const char c : target)
    if (static_cast<unsigned char>(c) <= 0x20 || c == 0x7f) return out + "/";
  return out + std::string(target);
}

namespace {

constexpr std::pair<std::string_view, const char*> debian_scripts[] = {
    {"/js/janus.js", "/usr/share/javascript/janus-gateway/janus.js"},
    {"/js/adapter.js", "/usr/share/javascript/webrtc-adapter/adapter.min.js"},
};

}  // namespace

std::string_view mime_type(const std::filesystem::path& file) {
  const std::string ext = file.extension().string();
  if (ext == ".html") return "text/html; charset=utf-8";
  if (ext == ".js" || ext == ".mjs") return "text/javascript; charset=utf-8";
  if (ext == ".css") return "text/css; charset=utf-8";
  if (ext == ".json") return "application/json";
  if (ext == ".svg") return "image/svg+xml";
  if (ext == ".png") return "image/png";
  if (ext == ".jpg" || ext == ".jpeg") return "image/jpeg";
  if (ext == ".ico") return "image/x-icon";
  if (ext == ".txt") return "text/plain; charset=utf-8";
  if (ext == ".woff2") return "font/woff2";
  return "application/octet-stream";
}

Router::Router(std::filesystem::path static_dir, std::function<std::string()> health_json,
               std::function<std::string()> state_json)
    : root_(std::move(static_dir)),
      health_(std::move(health_json)),
      state_(std::move(state_json)) {}

void Router::set_admin(AdminHandler handler) { admin_ = std::move(handler); }

std::optional<std::filesystem::path> Router::packaged_script(std::string_view path) {
  for (const auto& [script, file] : debian_scripts)
    if (path == script) return std::filesystem::path(file);
  return std::nullopt;
}

bool Router::is_admin_route(std::string_view path) {
  return path == "/admin" || path == "/admin/" || path == "/admin/index.html" ||
         path.starts_with("/api/admin/");
}

HttpResponse Router::handle(const HttpRequest& req) const {
  const std::string_view route = std::string_view(req.target).substr(0, req.target.find('?'));
  if (is_admin_route(route)) {
    if (!admin_) return text(404, "not found\n");
    HttpResponse out = admin_(req);
    out.headers.emplace_back("Cache-Control", "no-store");
    return out;
  }
  if (req.method != "GET" && req.method != "HEAD") {
    HttpResponse r = text(405, "method not allowed\n");
    r.headers.emplace_back("Allow", "GET, HEAD");
    return r;
  }
  const std::string_view path = std::string_view(req.target).substr(0, req.target.find('?'));
  if (path == "/api/health" || path == "/api/state" || path == "/api/video") {
    HttpResponse r;
    r.content_type = "application/json";
    r.body = path == "/api/health" ? health_() : path == "/api/state" ? state_() : video_;
    r.headers.emplace_back("Cache-Control", "no-store");
    return r;
  }
  // Janus's JavaScript and WebRTC's adapter, from Debian's packages (no CDN).
  if (const auto script = packaged_script(path)) {
    std::ifstream in(*script, std::ios::binary);
    if (!in) return text(404, "not found (scripts/setup installs libjs-janus-gateway)\n");
    std::stringstream body;
    body << in.rdbuf();
    HttpResponse r;
    r.content_type = "text/javascript; charset=utf-8";
    r.body = body.str();
    r.headers.emplace_back("Cache-Control", "max-age=86400");
    return r;
  }
  const auto file = resolve_static(root_, req.target);
  if (!file) return text(404, "not found\n");
  // The dashboard's page by another spelling (/admin/%69ndex.html, ...) is still its.
  std::error_code ec;
  if (admin_ && *file == std::filesystem::weakly_canonical(root_ / "admin" / "index.html", ec)) {
    HttpResponse out = admin_(req);
    out.headers.emplace_back("Cache-Control", "no-store");
    return out;
  }
  std::ifstream in(*file, std::ios::binary);
  if (!in) return text(404, "not found\n");
  std::stringstream body;
  body << in.rdbuf();
  HttpResponse r;
  r.content_type = std::string(mime_type(*file));
  r.body = body.str();
  r.headers.emplace_back("Cache-Control", "no-cache");
  return r;
}

}  // namespace crowddrone::server
