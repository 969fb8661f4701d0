// A strict RFC 4180 reader for the tests of the CSV export, independent of the
// code under test: records end with CRLF, a quoted field may hold commas,
// line breaks and doubled quotes, and anything else (a quote inside an
// unquoted field, an unterminated quote, a bare LF) is an error.
#pragma once

#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace csv {

using Record = std::vector<std::string>;

/// Every record of `text`, the header first. Throws std::runtime_error when
/// `text` is not RFC 4180 (with CRLF line ends, the last one included).
inline std::vector<Record> parse(std::string_view text) {
  std::vector<Record> records;
  Record record;
  std::string field;
  std::size_t i = 0;
  const auto fail = [&](const char* what) {
    throw std::runtime_error(std::string(what) + " at byte " + std::to_string(i));
  };
  while (i < text.size()) {
    if (text[i] == '"') {  // a quoted field, up to its closing quote
      for (++i;; ++i) {
        if (i >= text.size()) fail("an unterminated quoted field");
        if (text[i] != '"') {
          field += text[i];
        } else if (i + 1 < text.size() && text[i + 1] == '"') {
          field += '"';
          ++i;
        } else {
          ++i;
          break;
        }
      }
    } else {
      while (i < text.size() && text[i] != ',' && text[i] != '\r') {
        if (text[i] == '"' || text[i] == '\n') fail("a quote or line break in an unquoted field");
        field += text[i++];
      }
    }
    if (i < text.size() && text[i] == ',') {
      record.push_back(std::move(field));
      field.clear();
      ++i;
    } else if (text.substr(i, 2) == "\r\n") {
      record.push_back(std::move(field));
      field.clear();
      records.push_back(std::move(record));
      record.clear();
      i += 2;
    } else {
      fail("a field followed by something other than a comma or CRLF");
    }
  }
  if (!record.empty() || !field.empty()) fail("a last record without its CRLF");
  return records;
}

/// Whether `field` is a number as a spreadsheet reads one (all of it: an
/// optional sign, digits, a decimal point, an exponent), and not text.
inline bool is_number(const std::string& field) {
  if (field.empty()) return false;
  std::size_t used = 0;
  try {
    (void)std::stod(field, &used);
  } catch (const std::exception&) {
    return false;
  }
  return used == field.size() && field.find_first_not_of("0123456789+-.eE") == std::string::npos;
}

}  // namespace csv
