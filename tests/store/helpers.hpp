// Shared by the store tests: a fresh directory per test, and reads of a file
// through SQLite's own C API, independent of the code under test.
#pragma once

#include <sqlite3.h>

#include <filesystem>
#include <memory>
#include <stdexcept>
#include <string>

#include "tests/support/scratch.hpp"

namespace crowddrone::test {

/// An empty directory of the test's own, and the path of a database in it.
inline std::filesystem::path fresh(const std::string& name) {
  return scratch_dir("store-" + name) / "log.db";
}

/// The first column of the first row of `sql` on `file`, opened read-only by
/// a connection of its own; throws when the file or the query is not there.
inline double scalar(const std::filesystem::path& file, const std::string& sql) {
  sqlite3* raw = nullptr;
  const int rc = sqlite3_open_v2(file.c_str(), &raw, SQLITE_OPEN_READONLY, nullptr);
  const std::unique_ptr<sqlite3, int (*)(sqlite3*)> db(raw, sqlite3_close);
  if (rc != SQLITE_OK) throw std::runtime_error(file.string() + ": cannot open");
  sqlite3_stmt* s = nullptr;
  if (sqlite3_prepare_v2(raw, sql.c_str(), -1, &s, nullptr) != SQLITE_OK)
    throw std::runtime_error(sql + ": " + sqlite3_errmsg(raw));
  const std::unique_ptr<sqlite3_stmt, int (*)(sqlite3_stmt*)> stmt(s, sqlite3_finalize);
  return sqlite3_step(s) == SQLITE_ROW ? sqlite3_column_double(s, 0) : -1;
}

/// Runs `sql` on `file` (created when missing) with a connection of its own.
inline void exec(const std::filesystem::path& file, const std::string& sql) {
  sqlite3* raw = nullptr;
  const int rc =
      sqlite3_open_v2(file.c_str(), &raw, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, nullptr);
  const std::unique_ptr<sqlite3, int (*)(sqlite3*)> db(raw, sqlite3_close);
  if (rc != SQLITE_OK) throw std::runtime_error(file.string() + ": cannot open");
  sqlite3_busy_timeout(raw, 5000);
  char* err = nullptr;
  if (sqlite3_exec(raw, sql.c_str(), nullptr, nullptr, &err) != SQLITE_OK) {
    const std::string msg = err != nullptr ? err : "?";
    sqlite3_free(err);
    throw std::runtime_error(sql + ": " + msg);
  }
}

}  // namespace crowddrone::test
