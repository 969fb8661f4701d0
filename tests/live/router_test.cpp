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
  const Router router(
      root, [] { return std::string("{\"ok\":1}"); }, [] { return std::string("{}"); });
  CHECK(router.handle({"GET", "/"}).body == "<p>hi</p>");
  CHECK(router.handle({"GET", "/"}).content_type == "text/html; charset=utf-8");
  CHECK(router.handle({"GET", "/sub/a.js"}).content_type == "text/javascript; charset=utf-8");
  CHECK(router.handle({"GET", "/../secret.txt"}).status == 404);
  CHECK(router.handle({"DELETE", "/"}).status == 405);
  CHECK(router.handle({"GET", "/api/health"}).body == "{\"ok\":1}");
  CHECK(router.handle({"GET", "/api/health"}).content_type == "application/json");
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
}
