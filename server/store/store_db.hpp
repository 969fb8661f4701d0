// Inside the store (store.cpp, store_file.cpp): the open file and how a
// file is told from another; the meta table's reads and writes.
#pragma once

#include <sys/stat.h>

#include <array>
#include <cerrno>
#include <filesystem>
#include <optional>
#include <string>
#include <variant>

#include "server/store/store.hpp"

namespace crowddrone::server::store_detail {

namespace fs = std::filesystem;

/// Which file a path names: (st_dev, st_ino).
struct FileId {
  dev_t dev = 0;
  ino_t ino = 0;
  friend bool operator==(const FileId&, const FileId&) = default;
};

/// The file at `path`; nullopt when there is none (or it cannot be told).
inline std::optional<FileId> identity(const fs::path& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) return std::nullopt;
  return FileId{st.st_dev, st.st_ino};
}

/// True when `path` names no file at all (a failing stat for another reason
/// is no evidence that the file went away).
inline bool absent(const fs::path& path) {
  struct stat st {};
  return ::stat(path.c_str(), &st) != 0 && (errno == ENOENT || errno == ENOTDIR);
}

/// The database's -wal or -shm.
inline fs::path sibling(const fs::path& db, const char* suffix) { return db.string() + suffix; }

/// meta's value for `key`, if any.
std::optional<std::string> meta_value(sqlite::Connection& c, const std::string& key);
/// Sets meta's `key` (replacing it, or only when it is not there yet).
void put_meta(sqlite::Connection& c, const std::string& key, const std::string& value,
              bool replace);

}  // namespace crowddrone::server::store_detail

namespace crowddrone::server {

/// The open file: its connection, one prepared insert per row kind (indexed
/// like rows::Row), and which files the database, its -wal and -shm were
/// when opened.
struct Store::Db {
  sqlite::Connection conn;
  std::array<sqlite::Statement, std::variant_size_v<rows::Row>> insert;
  sqlite::Statement run_start;
  store_detail::FileId main;
  std::optional<store_detail::FileId> wal, shm;
};

}  // namespace crowddrone::server
