// The one RAII wrapper over SQLite's C API, for the store (writer thread,
// prepared inserts) and the log reader (read-only queries).
//
// Workload: a handful of statements prepared once and stepped hundreds of
// thousands of times a second by one thread; errors are rare and carry the
// file's name. A Connection and its Statements belong to one thread at a time
// (the caller serialises); every Statement must be destroyed before its
// Connection.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>

struct sqlite3;
struct sqlite3_stmt;

namespace crowddrone::server {

/// A failure of the run log; what() names the file. `code` is SQLite's
/// extended result code when SQLite reported the failure, else 0.
struct StoreError : std::runtime_error {
  explicit StoreError(const std::string& what, int sqlite_code = 0)
      : std::runtime_error(what), code(sqlite_code) {}
  int code = 0;
};

namespace sqlite {

/// True when `code` (extended or primary) is a constraint violation: the row
/// itself is refused, retrying it cannot help.
bool is_constraint(int code);

class Statement {
 public:
  Statement() = default;

  // Binds parameter `index` (1-based). Text is copied (SQLITE_TRANSIENT), so
  // the argument need not outlive the call. Throws StoreError.
  void bind(int index, std::int64_t value);
  void bind(int index, int value);
  void bind(int index, double value);  ///< NaN is stored as NULL (SQLite's rule)
  void bind(int index, std::string_view text);
  void bind(int index, const char* text) { bind(index, std::string_view(text)); }
  void bind(int index, std::nullopt_t);
  template <class T>
  void bind(int index, const std::optional<T>& value) {
    if (value)
      bind(index, *value);
    else
      bind(index, std::nullopt);
  }

  /// Runs one step: true when a row is ready to read, false when done.
  /// Throws StoreError (with SQLite's code) on failure; call reset() then.
  bool step();
  /// Makes the statement ready to run again; bindings stay.
  void reset();

  // Columns of the current row, 0-based. text() of NULL is "".
  std::int64_t int64(int column) const;
  int integer(int column) const;
  double real(int column) const;
  std::string text(int column) const;
  bool is_null(int column) const;

  int parameter_count() const;
  sqlite3_stmt* get() const { return stmt_.get(); }

 private:
  friend class Connection;
  struct Finalize {
    void operator()(sqlite3_stmt* s) const;
  };
  Statement(sqlite3_stmt* s, std::shared_ptr<const std::string> file)
      : stmt_(s), file_(std::move(file)) {}
  [[noreturn]] void fail(int rc, const char* what) const;

  std::unique_ptr<sqlite3_stmt, Finalize> stmt_;
  std::shared_ptr<const std::string> file_;  // for error messages
};

class Connection {
 public:
  /// Opens `file` with sqlite3_open_v2 `flags` (SQLITE_OPEN_*). Throws
  /// StoreError "<file>: cannot open the database: <reason>".
  static Connection open(const std::filesystem::path& file, int flags);

  /// Runs one or more statements without results. Throws StoreError
  /// "<file>: <SQLite's message>".
  void exec(const std::string& sql);
  /// As exec, but returns SQLite's result code instead of throwing.
  int exec_noexcept(const char* sql) noexcept;
  /// Prepares one statement; `persistent` for those kept for the whole run.
  Statement prepare(std::string_view sql, bool persistent = false);

  /// Waits up to `ms` for another connection's lock instead of failing at once.
  void busy_timeout(int ms);
  /// True when the main database was opened read-only (file permissions).
  bool read_only() const;
  /// Closing will not checkpoint, so SQLite will not delete the -wal and
  /// -shm files next to the database's name (for a file that is no longer
  /// the one at that name: they may not be ours).
  void no_checkpoint_on_close();

  std::string errmsg() const;
  int changes() const;
  std::int64_t last_insert_rowid() const;
  const std::string& file() const { return *file_; }
  sqlite3* get() const { return db_.get(); }

 private:
  struct Close {
    void operator()(sqlite3* db) const;
  };
  Connection(sqlite3* db, std::shared_ptr<const std::string> file)
      : db_(db), file_(std::move(file)) {}

  std::unique_ptr<sqlite3, Close> db_;
  std::shared_ptr<const std::string> file_;
};

}  // namespace sqlite
}  // namespace crowddrone::server
