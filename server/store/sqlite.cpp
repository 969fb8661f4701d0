// The RAII wrapper over SQLite's C API (see sqlite.hpp): every failure becomes
// a StoreError naming the file, with SQLite's own message and code.
#include "server/store/sqlite.hpp"

#include <sqlite3.h>

namespace crowddrone::server::sqlite {

bool is_constraint(int code) { return (code & 0xff) == SQLITE_CONSTRAINT; }

void Statement::Finalize::operator()(sqlite3_stmt* s) const { sqlite3_finalize(s); }

void Statement::fail(int rc, const char* what) const {
  // With extended result codes on, `rc` is the extended code too.
  throw StoreError(*file_ + ": " + what + ": " + sqlite3_errmsg(sqlite3_db_handle(stmt_.get())),
                   rc);
}

void Statement::bind(int index, std::int64_t value) {
  if (const int rc = sqlite3_bind_int64(stmt_.get(), index, value); rc != SQLITE_OK)
    fail(rc, "bind");
}
void Statement::bind(int index, int value) {
  if (const int rc = sqlite3_bind_int(stmt_.get(), index, value); rc != SQLITE_OK) fail(rc, "bind");
}
void Statement::bind(int index, double value) {
  if (const int rc = sqlite3_bind_double(stmt_.get(), index, value); rc != SQLITE_OK)
    fail(rc, "bind");
}
void Statement::bind(int index, std::string_view text) {
  const int rc = sqlite3_bind_text64(stmt_.get(), index, text.data(), text.size(), SQLITE_TRANSIENT,
                                     SQLITE_UTF8);
  if (rc != SQLITE_OK) fail(rc, "bind");
}
void Statement::bind(int index, std::nullopt_t /*null*/) {
  if (const int rc = sqlite3_bind_null(stmt_.get(), index); rc != SQLITE_OK) fail(rc, "bind");
}

bool Statement::step() {
  const int rc = sqlite3_step(stmt_.get());
  if (rc == SQLITE_ROW) return true;
  if (rc == SQLITE_DONE) return false;
  fail(rc, "step");
}
void Statement::reset() { sqlite3_reset(stmt_.get()); }

std::int64_t Statement::int64(int column) const {
  return sqlite3_column_int64(stmt_.get(), column);
}
int Statement::integer(int column) const { return sqlite3_column_int(stmt_.get(), column); }
double Statement::real(int column) const { return sqlite3_column_double(stmt_.get(), column); }
std::string Statement::text(int column) const {
  const unsigned char* t = sqlite3_column_text(stmt_.get(), column);
  if (t == nullptr) return {};
  return {reinterpret_cast<const char*>(t),
          static_cast<std::size_t>(sqlite3_column_bytes(stmt_.get(), column))};
}
bool Statement::is_null(int column) const {
  return sqlite3_column_type(stmt_.get(), column) == SQLITE_NULL;
}
int Statement::parameter_count() const { return sqlite3_bind_parameter_count(stmt_.get()); }

void Connection::Close::operator()(sqlite3* db) const { sqlite3_close_v2(db); }

Connection Connection::open(const std::filesystem::path& file, int flags) {
  auto name = std::make_shared<const std::string>(file.string());
  sqlite3* raw = nullptr;
  const int rc = sqlite3_open_v2(file.c_str(), &raw, flags, nullptr);
  Connection c(raw, name);  // closes `raw` even when the open failed
  if (rc != SQLITE_OK)
    throw StoreError(*name + ": cannot open the database: " +
                         (raw != nullptr ? sqlite3_errmsg(raw) : sqlite3_errstr(rc)),
                     rc);
  sqlite3_extended_result_codes(raw, 1);
  return c;
}

void Connection::exec(const std::string& sql) {
  char* err = nullptr;
  if (const int rc = sqlite3_exec(db_.get(), sql.c_str(), nullptr, nullptr, &err);
      rc != SQLITE_OK) {
    const std::string msg = err != nullptr ? err : sqlite3_errmsg(db_.get());
    sqlite3_free(err);
    throw StoreError(*file_ + ": " + msg, sqlite3_extended_errcode(db_.get()));
  }
}

int Connection::exec_noexcept(const char* sql) noexcept {
  return sqlite3_exec(db_.get(), sql, nullptr, nullptr, nullptr);
}

Statement Connection::prepare(std::string_view sql, bool persistent) {
  sqlite3_stmt* s = nullptr;
  const int rc = sqlite3_prepare_v3(db_.get(), sql.data(), static_cast<int>(sql.size()),
                                    persistent ? SQLITE_PREPARE_PERSISTENT : 0, &s, nullptr);
  if (rc != SQLITE_OK)
    throw StoreError(*file_ + ": " + sqlite3_errmsg(db_.get()),
                     sqlite3_extended_errcode(db_.get()));
  return {s, file_};
}

void Connection::busy_timeout(int ms) { sqlite3_busy_timeout(db_.get(), ms); }
bool Connection::read_only() const { return sqlite3_db_readonly(db_.get(), "main") == 1; }
void Connection::no_checkpoint_on_close() {
  sqlite3_db_config(db_.get(), SQLITE_DBCONFIG_NO_CKPT_ON_CLOSE, 1, nullptr);
}

std::string Connection::errmsg() const { return sqlite3_errmsg(db_.get()); }
int Connection::changes() const { return sqlite3_changes(db_.get()); }
std::int64_t Connection::last_insert_rowid() const { return sqlite3_last_insert_rowid(db_.get()); }

}  // namespace crowddrone::server::sqlite
