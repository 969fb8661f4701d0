// Routing without sockets: static files, MIME types, traversal in any spelling.
#include <catch2/catch.hpp>
#include <fstream>

#include "server/live/router.hpp"

using namespace crowddrone::server;
namespace fs = std::filesystem;

TEST_CASE("static paths never leave the static directory", "[http]") {
  const fs::path root = fs::temp_directory_path() / "crowddrone-router-test" / "static";
  fs::create_directories(root / "sub");
  { std::ofstream(root / "index.html") << "<p>hi</p>"; }
  { std::ofstream(root / "sub" / "a.js") << "x"; }
  { std::ofstream(root.parent_path() / "secret.txt") << "secret"; }
  std::error_code ec;
  fs::remove(root / "link", ec);
  fs::create_symlink(root.parent_path() / "secret.txt", root / "link");

  CHECK(resolve_static(root, "/") == fs::canonical(root / "index.html"));
  CHECK(resolve_static(root, "/index.html?x=1") == fs::canonical(root / "index.html"));
  CHECK(resolve_static(root, "/sub/a.js") == fs::canonical(root / "sub" / "a.js"));
  CHECK(resolve_static(root, "/sub%2Fa.js") == fs::canonical(root / "sub" / "a.js"));
  for (const char* bad :
       {"/../secret.txt", "/%2e%2e/secret.txt", "/%2E%2E%2Fsecret.txt", "/sub/../../secret.txt",
        "/..%5csecret.txt", "/sub\\..\\..\\secret.txt", "/link", "/index.html%00", "/%", "/%g1",
        "//index.html", "/./index.html", "index.html", "/sub", "/missing"}) {
    INFO(bad);
    CHECK_FALSE(resolve_static(root, bad).has_value());
  }
  auto get_req = [](std::string method, std::string target) {
    HttpRequest r;
    r.method = std::move(method);
    r.target = std::move(target);
    return r;
  };
  const Router router(
      root, [] { return std::string("{\"ok\":1}"); }, [] { return std::string("{}"); });
  CHECK(router.handle(get_req("GET", "/")).body == "<p>hi</p>");
  CHECK(router.handle(get_req("GET", "/")).content_type == "text/html; charset=utf-8");
  CHECK(router.handle(get_req("GET", "/sub/a.js")).content_type ==
        "text/javascript; charset=utf-8");
  CHECK(router.handle(get_req("GET", "/../secret.txt")).status == 404);
  CHECK(router.handle(get_req("DELETE", "/")).status == 405);
  CHECK(router.handle(get_req("GET", "/api/health")).body == "{\"ok\":1}");
  CHECK(router.handle(get_req("GET", "/api/health")).content_type == "application/json");
  CHECK(mime_type("a.png") == "image/png");
  CHECK(mime_type("a.unknown") == "application/octet-stream");
}

TEST_CASE("the worker is named by the page's workerId, or is anonymous", "[http]") {
  CHECK(worker_id_from_target("/ws?workerId=A1B2&assignmentId=X") == "A1B2");
  CHECK(worker_id_from_target("/ws?assignmentId=X&workerId=W9") == "W9");
  CHECK(worker_id_from_target("/ws") == "");
  CHECK(worker_id_from_target("/ws?workerId=") == "");
  CHECK(worker_id_from_target("/ws?workerId=" + std::string(65, 'x')) == "");
  CHECK(worker_id_from_target("/ws?workerId=" + std::string(64, 'x')) == std::string(64, 'x'));
  // Exact names only, and values decoded.
  CHECK(worker_id_from_target("/ws?fooworkerId=EVIL") == "");
  CHECK(worker_id_from_target("/ws?x=1&workerId=A%42+C") == "AB C");
  CHECK(query_param("/?turkSubmitTo=https%3A%2F%2Fwww.mturk.com&b=2", "turkSubmitTo") ==
        "https://www.mturk.com");
  CHECK(query_param("/?a=%4", "a") == "");   // a truncated escape
  CHECK(query_param("/?a=%zz", "a") == "");  // not hex
  CHECK(query_param("/?a=%00", "a") == "");  // no NUL
  CHECK(query_param("/?a", "a") == "");
  CHECK(query_param("/?a=1#frag", "a") == "1");
  CHECK(query_param("/?a=" + std::string(300, 'x'), "a") == "");
}

TEST_CASE("admin routes need the bearer token and POST", "[http]") {
  Router router(
      ".", [] { return std::string("{}"); }, [] { return std::string("{}"); });
  int calls = 0;
  router.set_admin("0123456789abcdef0123", [&](std::string_view action, const HttpRequest&) {
    ++calls;
    HttpResponse r;
    r.body = std::string(action);
    return r;
  });
  auto req = [](std::string method, std::string auth) {
    HttpRequest r;
    r.method = std::move(method);
    r.target = "/api/admin/call?x=1";
    r.authorization = std::move(auth);
    return r;
  };
  CHECK(router.handle(req("POST", "")).status == 401);
  CHECK(router.handle(req("POST", "Bearer 0123456789abcdef012")).status == 401);    // a prefix
  CHECK(router.handle(req("POST", "Bearer 0123456789abcdef01234")).status == 401);  // longer
  CHECK(router.handle(req("POST", "Basic 0123456789abcdef0123")).status == 401);
  CHECK(router.handle(req("POST", "0123456789abcdef0123")).status == 401);
  CHECK(calls == 0);
  CHECK(router.handle(req("GET", "Bearer 0123456789abcdef0123")).status == 405);
  const HttpResponse ok = router.handle(req("POST", "Bearer 0123456789abcdef0123"));
  CHECK(ok.status == 200);
  CHECK(ok.body == "call");
  CHECK(calls == 1);
  // No admin set: every admin route is 401, whatever the header.
  const Router bare(
      ".", [] { return std::string("{}"); }, [] { return std::string("{}"); });
  CHECK(bare.handle(req("POST", "Bearer ")).status == 401);
}
