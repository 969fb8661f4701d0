// The dashboard's HTTP (dashboard.hpp): the page, the login, and the read
// API (overview, runs, one run, export); a control goes to dashboard_controls.cpp.
#include <algorithm>
#include <charconv>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>

#include "server/admin/dashboard.hpp"
#include "server/admin/dashboard_util.hpp"
#include "server/admin/export.hpp"
#include "server/base/log.hpp"

namespace crowddrone::server::admin {

using nlohmann::json;
using namespace detail;

namespace {

constexpr std::string_view api_prefix = "/api/admin/";

HttpResponse json_response(int status, const json& body) {
  HttpResponse r;
  r.status = status;
  r.content_type = "application/json";
  r.body = dump(body);
  return r;
}

HttpResponse failure(int status, const std::string& error) {
  return json_response(status, {{"ok", false}, {"error", error}});
}

std::optional<std::int64_t> parse_int(std::string_view text) {
  std::int64_t v = 0;
  const auto r = std::from_chars(text.data(), text.data() + text.size(), v);
  if (r.ec != std::errc() || r.ptr != text.data() + text.size()) return std::nullopt;
  return v;
}

std::string read_file(const std::filesystem::path& file) {
  std::ifstream in(file, std::ios::binary);
  if (!in) return {};
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

constexpr std::string_view reads[] = {"overview", "runs", "run", "export"};

}  // namespace

HttpResponse Dashboard::handle(const HttpRequest& req) {
  const std::string_view route = std::string_view(req.target).substr(0, req.target.find('?'));
  if (!route.starts_with(api_prefix)) return page(req);
  // No bearer token (no header, another scheme, an empty one) is a 401 the
  // gate does not count (gate.hpp).
  const std::string_view token = Gate::bearer(req.authorization).value_or(std::string_view{});
  const double now = steady_s();
  const AdminAuth auth = gate_.check(token, req.remote, now);
  if (auth == AdminAuth::limited) {
    HttpResponse r = failure(429, "too many wrong tokens from this address: try again later");
    r.headers.emplace_back(
        "Retry-After",
        std::to_string(static_cast<int>(std::ceil(gate_.retry_after_s(req.remote, now)))));
    return r;
  }
  if (auth == AdminAuth::wrong) {
    log().warn("admin: {} {} from {}: {} token", req.method, route, req.remote,
               token.empty() ? "no" : "a wrong");
    HttpResponse r = failure(401, "the admin token is missing or wrong");
    r.headers.emplace_back("WWW-Authenticate", "Bearer");
    return r;
  }
  return api(req, route.substr(api_prefix.size()));
}

HttpResponse Dashboard::page(const HttpRequest& req) {
  if (req.method != "GET" && req.method != "HEAD") {
    HttpResponse r = failure(405, "use GET");
    r.headers.emplace_back("Allow", "GET, HEAD");
    return r;
  }
  // The page itself holds no data, but it is served only with the token in
  // the URL (the start-up line prints it); without, a login page (401).
  const std::string token = query_param(req.target, "token", 256);
  AdminAuth auth = AdminAuth::wrong;
  if (!token.empty()) auth = gate_.check(token, req.remote, steady_s());
  HttpResponse r;
  r.content_type = "text/html; charset=utf-8";
  r.headers.emplace_back("Referrer-Policy", "no-referrer");  // the token stays here
  if (auth == AdminAuth::ok) {
    r.body = read_file(src_.static_dir / "admin" / "index.html");
    if (r.body.empty()) return failure(500, "static/admin/index.html is missing");
    return r;
  }
  if (!token.empty()) log().warn("admin: /admin with a wrong token from {}", req.remote);
  r.status = auth == AdminAuth::limited ? 429 : 401;
  r.body = read_file(src_.static_dir / "admin" / "login.html");
  if (r.body.empty())
    r.body =
        "<!doctype html><title>CrowdDrone admin</title><p>Open the admin URL the server "
        "printed.</p>";
  return r;
}

HttpResponse Dashboard::api(const HttpRequest& req, std::string_view name) {
  const bool is_control = detail::is_control(name);
  const bool is_read = std::find(std::begin(reads), std::end(reads), name) != std::end(reads);
  if (!is_control && !is_read) return failure(404, "no admin endpoint '" + std::string(name) + "'");
  const std::string want = is_control ? "POST" : "GET";
  if (req.method != want && !(is_read && req.method == "HEAD")) {
    HttpResponse r = failure(405, "use " + want);
    r.headers.emplace_back("Allow", is_control ? "POST" : "GET, HEAD");
    return r;
  }
  if (is_control) {
    const json body = req.body.empty() ? json::object() : json::parse(req.body, nullptr, false);
    if (!body.is_object()) return failure(400, "the body must be a JSON object");
    const std::shared_ptr<const LiveState> before = src_.run.state();  // the run it was asked in
    const double run_t = src_.run.time_s();
    Control c;
    try {
      c = control(name, body);
    } catch (const std::exception& e) {  // a run that could not begin, ...: said, and logged
      log().error("admin: {} failed: {}", name, e.what());
      c = {500, {{"ok", false}, {"error", std::string(name) + " failed: " + e.what()}}};
    }
    log_action(name, body, c, *before, run_t, req.remote);
    return json_response(c.status, c.body);
  }
  try {
    if (name == "overview") {
      HttpResponse r;
      r.content_type = "application/json";
      r.body = *hello();
      return r;
    }
    if (name == "runs") return json_response(200, catalog_.list());
    const std::optional<std::int64_t> run =
        parse_int(query_param(req.target, name == "run" ? "id" : "run", 20));
    if (!run || *run <= 0)
      return failure(400,
                     "give the run's id: ?" + std::string(name == "run" ? "id" : "run") + "=N");
    if (name == "run") {
      if (!catalog_.has(*run)) return failure(404, "no run " + std::to_string(*run));
      return json_response(200, catalog_.detail(*run));
    }
    const std::string table = query_param(req.target, "table", 32);
    HttpResponse r;
    r.content_type = "text/csv; charset=utf-8";
    r.stream = csv_export(src_.config.database, *run, table);
    r.headers.emplace_back(
        "Content-Disposition",
        "attachment; filename=\"run-" + std::to_string(*run) + "-" + table + ".csv\"");
    return r;
  } catch (const ExportError& e) {
    return failure(e.status, e.what());
  } catch (const std::exception& e) {
    log().error("admin: {}: {}", req.target, e.what());
    return failure(500, e.what());
  }
}

}  // namespace crowddrone::server::admin
