// The RAII SQLite wrapper: binds of every type (NULL included), steps and
// columns, and errors that name the file and carry SQLite's code.
#include <sqlite3.h>

#include <catch2/catch.hpp>
#include <cmath>
#include <limits>
#include <optional>
#include <string>

#include "server/store/sqlite.hpp"
#include "tests/store/helpers.hpp"

using namespace crowddrone::server;
using crowddrone::test::fresh;

TEST_CASE("the SQLite wrapper binds, steps and reads every column type", "[store][sqlite]") {
  const auto file = fresh("sqlite-types");
  sqlite::Connection c = sqlite::Connection::open(file, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE);
  c.exec("CREATE TABLE t (i INTEGER, j INTEGER, d REAL, s TEXT, n TEXT, o INTEGER)");
  sqlite::Statement ins = c.prepare("INSERT INTO t VALUES (?,?,?,?,?,?)");
  CHECK(ins.parameter_count() == 6);
  const std::string text = "with \"quotes\" and more";
  ins.bind(1, std::int64_t{1} << 40);
  ins.bind(2, -7);
  ins.bind(3, 0.1 + 0.2);
  ins.bind(4, std::string_view(text.data(), 10));  // not NUL-terminated there
  ins.bind(5, std::nullopt);
  ins.bind(6, std::optional<std::int64_t>{});
  CHECK_FALSE(ins.step());
  ins.reset();
  CHECK(c.changes() == 1);
  CHECK(c.last_insert_rowid() == 1);
  ins.bind(6, std::optional<std::int64_t>{5});  // the rest stays bound
  CHECK_FALSE(ins.step());
  CHECK(c.last_insert_rowid() == 2);

  sqlite::Statement q = c.prepare("SELECT i, j, d, s, n, o FROM t ORDER BY rowid");
  REQUIRE(q.step());
  CHECK(q.int64(0) == std::int64_t{1} << 40);
  CHECK(q.integer(1) == -7);
  CHECK(q.real(2) == 0.1 + 0.2);  // bit for bit
  CHECK(q.text(3) == "with \"quot");
  CHECK(q.is_null(4));
  CHECK(q.text(4).empty());
  CHECK(q.is_null(5));
  REQUIRE(q.step());
  CHECK(q.int64(5) == 5);
  CHECK_FALSE(q.step());
}

TEST_CASE("the SQLite wrapper's errors name the file and carry SQLite's code", "[store][sqlite]") {
  const auto file = fresh("sqlite-errors");
  CHECK_THROWS_WITH(sqlite::Connection::open(file.parent_path() / "no" / "such.db",
                                             SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE),
                    Catch::Contains("no/such.db") && Catch::Contains("cannot open the database"));
  sqlite::Connection c = sqlite::Connection::open(file, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE);
  CHECK_THROWS_WITH(c.exec("NOT SQL"), Catch::Contains(file.string()) && Catch::Contains("syntax"));
  CHECK_THROWS_WITH(c.prepare("SELECT * FROM nowhere"),
                    Catch::Contains(file.string()) && Catch::Contains("no such table"));
  c.exec("CREATE TABLE t (x REAL NOT NULL)");
  sqlite::Statement ins = c.prepare("INSERT INTO t VALUES (?)");
  ins.bind(1, std::numeric_limits<double>::quiet_NaN());  // SQLite stores NaN as NULL
  try {
    ins.step();
    FAIL("a NULL went into a NOT NULL column");
  } catch (const StoreError& e) {
    CHECK_THAT(e.what(), Catch::Contains(file.string()) && Catch::Contains("NOT NULL"));
    CHECK(sqlite::is_constraint(e.code));
    CHECK(e.code == SQLITE_CONSTRAINT_NOTNULL);
  }
  ins.reset();
  CHECK_THROWS_AS(ins.bind(2, 1), StoreError);  // no such parameter
  CHECK_FALSE(sqlite::is_constraint(SQLITE_FULL));

  sqlite::Connection ro = sqlite::Connection::open(file, SQLITE_OPEN_READONLY);
  CHECK(ro.read_only());
  CHECK_THROWS_WITH(ro.exec("INSERT INTO t VALUES (1)"), Catch::Contains("readonly"));
}
