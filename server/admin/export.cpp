#include "server/admin/export.hpp"

#include <sqlite3.h>

#include <array>
#include <charconv>
#include <memory>

#include "server/store/sqlite.hpp"

namespace crowddrone::server::admin {

namespace {

struct Table {
  std::string_view name;
  std::string_view sql;  // one parameter: the run
};

// Columns as stored (run time t in seconds; the schema is in docs/LOG.md).
constexpr std::array<Table, 5> tables{{
    {"votes", "SELECT t, worker, action, accepted, reason FROM votes WHERE run = ? ORDER BY rowid"},
    {"decisions", "SELECT t, linear, angular FROM decisions WHERE run = ? ORDER BY rowid"},
    {"trajectory",
     "SELECT t, x, y, z, yaw, vx, vy, vz, yaw_rate, linear, angular, executing FROM trajectory "
     "WHERE run = ? ORDER BY rowid"},
    {"events", "SELECT t, kind, idx, data FROM events WHERE run = ? ORDER BY rowid"},
    {"workers",
     "SELECT worker, name, kind, joined_t, left_t FROM workers WHERE run = ? ORDER BY worker"},
}};

void append_value(std::string& out, const sqlite::Statement& s, int column) {
  // Typed by what SQLite holds: a number the store wrote as one stays a number.
  switch (sqlite3_column_type(s.get(), column)) {
    case SQLITE_NULL: return;
    case SQLITE_INTEGER: append_csv_field(out, s.int64(column)); return;
    case SQLITE_FLOAT: append_csv_field(out, s.real(column)); return;
    default: append_csv_field(out, s.text(column));
  }
}

}  // namespace

std::span<const std::string_view> export_tables() {
  static const auto names = [] {
    std::array<std::string_view, tables.size()> n{};
    for (std::size_t i = 0; i < tables.size(); ++i) n[i] = tables[i].name;
    return n;
  }();
  return names;
}

void append_csv_field(std::string& out, const CsvCell& cell) {
  if (const auto* n = std::get_if<std::int64_t>(&cell)) {
    out += std::to_string(*n);
    return;
  }
  if (const auto* x = std::get_if<double>(&cell)) {
    char buf[32];
    const auto r = std::to_chars(buf, buf + sizeof buf, *x);  // shortest round trip
    out.append(buf, r.ptr);
    return;
  }
  const auto* text = std::get_if<std::string_view>(&cell);
  if (text == nullptr) return;  // NULL
  // What a spreadsheet takes for the start of a formula (tab and CR: it may
  // skip them first); a ' before it makes the cell text (OWASP).
  constexpr std::string_view formula_start = "=+-@\t\r";
  const bool formula =
      !text->empty() && formula_start.find(text->front()) != std::string_view::npos;
  const bool quoted = text->find_first_of(",\"\r\n") != std::string_view::npos;
  if (quoted) out += '"';
  if (formula) out += '\'';
  for (const char c : *text) {
    if (c == '"') out += '"';
    out += c;
  }
  if (quoted) out += '"';
}

std::function<bool(std::string&)> csv_export(const std::filesystem::path& db, std::int64_t run,
                                             std::string_view table, int chunk_rows) {
  const Table* t = nullptr;
  for (const Table& x : tables)
    if (x.name == table) t = &x;
  if (t == nullptr) {
    std::string all;
    for (const Table& x : tables) all += (all.empty() ? "" : ", ") + std::string(x.name);
    throw ExportError(400, "table must be one of " + all);
  }
  std::error_code ec;
  if (!std::filesystem::exists(db, ec)) throw ExportError(404, "no database yet");
  struct Cursor {
    sqlite::Connection c;
    sqlite::Statement s;
    bool header = true;
  };
  sqlite::Connection c = sqlite::Connection::open(db, SQLITE_OPEN_READONLY);
  c.busy_timeout(2000);
  {
    sqlite::Statement exists = c.prepare("SELECT 1 FROM runs WHERE id = ?");
    exists.bind(1, run);
    if (!exists.step()) throw ExportError(404, "no run " + std::to_string(run));
  }
  sqlite::Statement s = c.prepare(t->sql);
  s.bind(1, run);
  auto cursor = std::make_shared<Cursor>(Cursor{std::move(c), std::move(s)});
  return [cursor, chunk_rows](std::string& out) {
    sqlite::Statement& st = cursor->s;
    const int columns = sqlite3_column_count(st.get());
    if (cursor->header) {
      cursor->header = false;
      for (int i = 0; i < columns; ++i) {
        if (i > 0) out += ',';
        append_csv_field(out, sqlite3_column_name(st.get(), i));
      }
      out += "\r\n";
    }
    for (int n = 0; n < chunk_rows; ++n) {
      if (!st.step()) return false;
      for (int i = 0; i < columns; ++i) {
        if (i > 0) out += ',';
        append_value(out, st, i);
      }
      out += "\r\n";
    }
    return true;
  };
}

}  // namespace crowddrone::server::admin
