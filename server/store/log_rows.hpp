// The reads of study_log.cpp and mturk_log.cpp share one way in: a read-only
// connection of their own (WAL: they see the last commit of a Store writing
// the same file), only when the file's schema has their tables, one query,
// rows by column. Internal to server/store/.
#pragma once

#include <sqlite3.h>

#include <filesystem>
#include <optional>
#include <string>
#include <string_view>

#include "server/store/sqlite.hpp"

namespace crowddrone::server::log_rows {

/// A read-only connection on `file` when its schema is `min_version` or later;
/// nullopt when the file does not exist or is older.
inline std::optional<sqlite::Connection> open_at(const std::filesystem::path& file,
                                                 int min_version) {
  std::error_code ec;
  if (!std::filesystem::exists(file, ec)) return std::nullopt;
  sqlite::Connection c = sqlite::Connection::open(file, SQLITE_OPEN_READONLY);
  c.busy_timeout(2000);  // a Store checkpointing the WAL at that moment
  sqlite::Statement v = c.prepare("PRAGMA user_version");
  if (!v.step() || v.integer(0) < min_version) return std::nullopt;
  return c;
}

/// Runs `sql` on `file` and calls `row` for each result row; nothing when the
/// file is older than `min_version`. A query the file cannot run throws
/// StoreError: "FILE: not a CrowdDrone `what` (...)".
template <class F>
void each(const std::filesystem::path& file, int min_version, std::string_view what,
          std::string_view sql, F&& row) {
  std::optional<sqlite::Connection> c = open_at(file, min_version);
  if (!c) return;
  std::optional<sqlite::Statement> s;
  try {
    s.emplace(c->prepare(sql));
  } catch (const StoreError& e) {
    throw StoreError(
        c->file() + ": not a CrowdDrone " + std::string(what) + " (" + c->errmsg() + ")", e.code);
  }
  while (s->step()) row(*s);
}

}  // namespace crowddrone::server::log_rows
