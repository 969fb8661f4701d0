// Routing without sockets: static files, MIME types, traversal in any spelling.
#include <unistd.h>

#include <catch2/catch.hpp>
#include <fstream>

#include "server/live/router.hpp"
#include "tests/support/scratch.hpp"

using namespace crowddrone::server;
namespace fs = std::filesystem;

TEST_CASE("static paths never leave the static directory", "[http]") {
  const fs::path root = crowddrone::test::scratch_dir("router-test") / "static";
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

TEST_CASE("query parameters: exact names, decoded, bounded", "[http]") {
  CHECK(query_param("/ws?workerId=A1B2&assignmentId=X", "workerId", 64) == "A1B2");
  CHECK(query_param("/ws?assignmentId=X&workerId=W9", "workerId", 64) == "W9");
  CHECK(query_param("/ws", "workerId", 64) == "");
  CHECK(query_param("/ws?workerId=", "workerId", 64) == "");
  CHECK(query_param("/ws?workerId=" + std::string(65, 'x'), "workerId", 64) == "");
  CHECK(query_param("/ws?workerId=" + std::string(64, 'x'), "workerId", 64) ==
        std::string(64, 'x'));
  // Exact names only, and values decoded.
  CHECK(query_param("/ws?fooworkerId=EVIL", "workerId", 64) == "");
  CHECK(query_param("/ws?x=1&workerId=A%42+C", "workerId", 64) == "AB C");
  CHECK(query_param("/?turkSubmitTo=https%3A%2F%2Fwww.mturk.com&b=2", "turkSubmitTo") ==
        "https://www.mturk.com");
  CHECK(query_param("/?a=%4", "a") == "");   // a truncated escape
  CHECK(query_param("/?a=%zz", "a") == "");  // not hex
  CHECK(query_param("/?a=%00", "a") == "");  // no NUL
  CHECK(query_param("/?a", "a") == "");
  CHECK(query_param("/?a=1#frag", "a") == "1");
  CHECK(query_param("/?a=" + std::string(300, 'x'), "a") == "");
}

TEST_CASE("the dashboard's routes go to the admin handler, and only those", "[http]") {
  Router router(
      ".", [] { return std::string("{}"); }, [] { return std::string("{}"); });
  auto req = [](std::string method, std::string target) {
    HttpRequest r;
    r.method = std::move(method);
    r.target = std::move(target);
    return r;
  };
  // No handler: 404, never the static file that might be there.
  CHECK(router.handle(req("POST", "/api/admin/call")).status == 404);
  CHECK(router.handle(req("GET", "/admin?token=x")).status == 404);
  std::vector<std::string> seen;
  router.set_admin([&](const HttpRequest& r) {
    seen.push_back(r.method + " " + r.target);
    HttpResponse out;
    out.status = 418;
    return out;
  });
  for (const char* target : {"/admin", "/admin?token=x", "/admin/", "/admin/index.html",
                             "/api/admin/call", "/api/admin/export?run=1&table=votes"})
    CHECK(router.handle(req("GET", target)).status == 418);
  CHECK(router.handle(req("POST", "/api/admin/x")).status == 418);
  REQUIRE(seen.size() == 7);
  CHECK(seen[1] == "GET /admin?token=x");
  // Not the dashboard's: the page's assets, and names that only start alike.
  CHECK(!Router::is_admin_route("/admin/admin.js"));
  CHECK(!Router::is_admin_route("/administrator"));
  CHECK(!Router::is_admin_route("/api/adminx"));
  CHECK(Router::is_admin_route("/api/admin/runs"));
  CHECK(router.handle(req("GET", "/administrator")).status == 404);
  CHECK(seen.size() == 7);

  // The page's file by any other spelling goes to the handler too; its assets do not.
  const auto dir = crowddrone::test::scratch_dir("router-admin");
  std::filesystem::create_directories(dir / "admin");
  std::ofstream(dir / "admin" / "index.html") << "page";
  std::ofstream(dir / "admin" / "admin.js") << "code";
  Router with_files(
      dir, [] { return std::string("{}"); }, [] { return std::string("{}"); });
  with_files.set_admin([](const HttpRequest&) {
    HttpResponse out;
    out.status = 418;
    return out;
  });
  CHECK(with_files.handle(req("GET", "/admin/%69ndex.html")).status == 418);
  CHECK(with_files.handle(req("GET", "/admin/index.html/")).status == 418);
  const HttpResponse js = with_files.handle(req("GET", "/admin/admin.js"));
  CHECK(js.status == 200);
  CHECK(js.body == "code");
  std::filesystem::remove_all(dir);
}

TEST_CASE("/api/video says the transport, and /js/ serves Debian's Janus and adapter scripts",
          "[http]") {
  Router router(
      ".", [] { return std::string("{}"); }, [] { return std::string("{}"); });
  HttpRequest r;
  r.method = "GET";
  r.target = "/api/video";
  HttpResponse v = router.handle(r);
  CHECK(v.status == 200);
  CHECK(v.content_type == "application/json");
  CHECK(v.body == R"({"transport":"mjpeg"})");
  router.set_video(R"({"transport":"webrtc","janus_port":8188,"mountpoint":1})");
  CHECK(router.handle(r).body == R"({"transport":"webrtc","janus_port":8188,"mountpoint":1})");
  for (const char* path : {"/js/janus.js", "/js/adapter.js"}) {
    r.target = path;
    const auto file = Router::packaged_script(path);
    REQUIRE(file);
    const HttpResponse s = router.handle(r);
    INFO(path);
    if (fs::exists(*file)) {
      CHECK(s.status == 200);
      CHECK(s.content_type == "text/javascript; charset=utf-8");
      CHECK(s.body.size() == fs::file_size(*file));
    } else {
      CHECK(s.status == 404);
    }
  }
  CHECK_FALSE(Router::packaged_script("/js/other.js"));
  r.target = "/js/other.js";
  CHECK(router.handle(r).status == 404);
}
