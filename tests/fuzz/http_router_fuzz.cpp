// HTTP routing and target decoding (server/live/router.hpp): resolve_static,
// query_param, https_location and Router::handle on a throwaway static
// directory made once per process under /tmp (index.html, sub/a.js,
// admin/index.html, a link to a secret outside it, the secret itself beside it).
//
// Input: the first byte picks the method (low 3 bits), the query parameter
// asked for (next 3 bits) and whether an admin handler is set (top bit);
// the second byte is query_param's max_bytes; the rest is the target. The
// seeds start with two spaces: GET, workerId, admin set, 32 bytes.
//
// Checked: nothing throws; a resolved file is a regular file under the
// root, never the secret; query_param's value never holds a NUL, is at most
// max_bytes, and is "" without a '?'; https_location is "" or an https://
// URL without spaces or control characters; handle answers 200 exactly for the
// API, the admin routes and the files resolve_static finds (with their bytes
// and MIME type) and 404 or 405 otherwise; the admin handler sees only what
// is its own.
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <string_view>

#include "server/live/router.hpp"
#include "tests/fuzz/check.hpp"

namespace fs = std::filesystem;
using namespace crowddrone::server;

namespace {

fs::path root;    // canonical
fs::path secret;  // outside root

std::string contents(const fs::path& file) {
  std::ifstream in(file, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

bool under(const fs::path& base, const fs::path& p) {
  auto b = base.begin();
  for (auto it = p.begin(); b != base.end(); ++b, ++it)
    if (it == p.end() || *it != *b) return false;
  return true;
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  const fs::path dir =
      fs::temp_directory_path() / ("crowddrone-fuzz-router-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir / "static" / "sub");
  fs::create_directories(dir / "static" / "admin");
  std::ofstream(dir / "static" / "index.html") << "<!doctype html><p>worker page</p>";
  std::ofstream(dir / "static" / "sub" / "a.js") << "export const a = 1;";
  std::ofstream(dir / "static" / "admin" / "index.html") << "<p>dashboard</p>";
  std::ofstream(dir / "secret.txt") << "secret";
  fs::create_symlink(dir / "secret.txt", dir / "static" / "link");
  root = fs::canonical(dir / "static");
  static const fs::path made = dir;
  std::atexit([] {
    std::error_code ec;
    fs::remove_all(made, ec);
  });
  secret = fs::canonical(dir / "secret.txt");
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 2) return 0;
  static constexpr std::array<const char*, 8> methods = {"GET",    "HEAD", "POST", "PUT",
                                                         "DELETE", "get",  "",     "OPTIONS"};
  static constexpr std::array<const char*, 8> names = {
      "assignmentId", "hitId", "turkSubmitTo", "token", "workerId", "", "a b", "x"};
  HttpRequest req;
  req.method = methods[data[0] & 7];
  const std::string_view name = names[(data[0] >> 3) & 7];
  const bool with_admin = (data[0] & 0x80) == 0;
  const std::size_t max_bytes = data[1];
  req.target.assign(reinterpret_cast<const char*>(data) + 2, size - 2);
  const std::string_view target = req.target;

  const auto file = resolve_static(root, target);
  if (file) {
    FUZZ_CHECK(under(root, *file), "resolve_static: a file outside the root");
    FUZZ_CHECK(*file != secret, "resolve_static: the secret");
    FUZZ_CHECK(fs::is_regular_file(*file), "resolve_static: not a regular file");
  }

  const std::string value = query_param(target, name, max_bytes);
  FUZZ_CHECK(value.find('\0') == std::string::npos, "query_param: a NUL");
  FUZZ_CHECK(value.size() <= max_bytes, "query_param: longer than max_bytes");
  FUZZ_CHECK(target.find('?') != std::string_view::npos || value.empty(),
             "query_param: a value without a query");
  // The target as both a Host header and a target: a redirect never leaves
  // the https scheme, and never carries a byte that could split the header.
  const std::string location = https_location(target, target, 8443);
  FUZZ_CHECK(location.empty() || location.starts_with("https://"), "https_location: scheme");
  FUZZ_CHECK(
      std::none_of(location.begin(), location.end(),
                   [](char c) { return static_cast<unsigned char>(c) <= 0x20 || c == 0x7f; }),
      "https_location: a space or control character");

  Router router(
      root, [] { return std::string("{\"status\":\"ok\"}"); }, [] { return std::string("{}"); });
  int admin_calls = 0;
  if (with_admin)
    router.set_admin([&](const HttpRequest&) {
      ++admin_calls;
      HttpResponse r;
      r.status = 401;
      return r;
    });
  const HttpResponse res = router.handle(req);
  const std::string_view path = target.substr(0, target.find('?'));
  const bool api = path == "/api/health" || path == "/api/state" || path == "/api/video";
  const auto script = Router::packaged_script(path);
  const bool get = req.method == "GET" || req.method == "HEAD";
  if (admin_calls > 0) {
    FUZZ_CHECK(admin_calls == 1, "handle: the admin handler called twice");
    FUZZ_CHECK(res.status == 401, "handle: not the admin handler's answer");
    FUZZ_CHECK(
        Router::is_admin_route(path) || (get && file && *file == root / "admin" / "index.html"),
        "handle: the admin handler got a request that is not its own");
    return 0;
  }
  FUZZ_CHECK(!(with_admin && Router::is_admin_route(path)), "handle: an admin route not handed on");
  if (Router::is_admin_route(path)) {
    FUZZ_CHECK(res.status == 404, "handle: an admin route without a handler");
  } else if (!get) {
    FUZZ_CHECK(res.status == 405, "handle: a method other than GET or HEAD not 405");
  } else if (api) {
    FUZZ_CHECK(res.status == 200 && res.content_type == "application/json", "handle: the API");
  } else if (script) {
    FUZZ_CHECK(res.status == (std::filesystem::exists(*script) ? 200 : 404) &&
                   (res.status != 200 || res.body == contents(*script)),
               "handle: a packaged script not served as its file");
  } else if (file) {
    FUZZ_CHECK(res.status == 200, "handle: a resolved file not served");
    FUZZ_CHECK(res.body == contents(*file), "handle: another file's bytes");
    FUZZ_CHECK(res.content_type == mime_type(*file), "handle: another MIME type");
  } else {
    FUZZ_CHECK(res.status == 404, "handle: an unresolved path not 404");
  }
  return 0;
}
