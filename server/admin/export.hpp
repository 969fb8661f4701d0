// CSV export of one run's rows (votes, decisions, trajectory, events,
// workers), read from the log file on a read-only connection of its own and
// produced in chunks, so that a run of millions of votes costs one chunk of
// memory. RFC 4180: a header line, commas, CRLF line ends, fields with a
// comma, quote or line break quoted (quotes doubled). Safe to open in a
// spreadsheet (OWASP's rule against CSV injection): a text field that begins
// with = + - @, tab or CR gets a ' before it, so that it is read as text,
// never run as a formula; numbers are written as numbers (-1.5 stays -1.5).
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <variant>

namespace crowddrone::server::admin {

struct ExportError : std::runtime_error {
  int status;  ///< the HTTP status to answer with (400 bad table, 404 no such run)
  ExportError(int http_status, const std::string& what)
      : std::runtime_error(what), status(http_status) {}
};

/// The tables that can be exported, in the order the page lists them.
std::span<const std::string_view> export_tables();

/// A producer of the CSV of `table` for `run`: each call appends the next
/// chunk (about `chunk_rows` rows; the first begins with the header) and
/// returns false once it has appended the last. Throws ExportError for an
/// unknown table or run, StoreError when the file cannot be read.
std::function<bool(std::string&)> csv_export(const std::filesystem::path& db, std::int64_t run,
                                             std::string_view table, int chunk_rows = 2000);

/// One cell as the code has it (not as its text looks): empty (SQL NULL), a
/// number, or text.
using CsvCell = std::variant<std::monostate, std::int64_t, double, std::string_view>;

/// Appends one CSV field. A number as written (a double by its shortest
/// round trip), never quoted nor prefixed; text with a ' before it when it
/// begins with =, +, -, @, tab or CR (which a spreadsheet would run as a
/// formula), then quoted when it holds a comma, quote or line break (quotes
/// doubled, the ' inside the quotes); NULL as an empty field.
void append_csv_field(std::string& out, const CsvCell& cell);

}  // namespace crowddrone::server::admin
