// SPDX-License-Identifier: BSD-3-Clause
#include "kdereg/table_reader.h"

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>

#include "kdereg/errors.h"

namespace kdereg {
namespace {

[[noreturn]] void fail(const std::string& name, int line, const std::string& what) {
  throw InvalidInput(name + ":" + std::to_string(line) + ": " + what);
}

bool isBlank(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f'; }

// Splits on commas and blanks: the line is cut at commas, each piece at runs of blanks. A piece
// that is only blanks (two commas in a row, a leading or trailing comma) is an empty field "".
std::vector<std::string> splitFields(const std::string& text) {
  std::vector<std::string> fields;
  const bool has_comma = text.find(',') != std::string::npos;
  std::size_t start = 0;
  while (true) {
    const std::size_t comma = text.find(',', start);
    const std::string piece = text.substr(start, comma == std::string::npos ? std::string::npos
                                                                            : comma - start);
    std::size_t count = 0;
    std::string cur;
    for (char c : piece) {
      if (isBlank(c)) {
        if (!cur.empty()) fields.push_back(cur), cur.clear(), ++count;
      } else {
        cur.push_back(c);
      }
    }
    if (!cur.empty()) fields.push_back(cur), ++count;
    if (count == 0 && has_comma) fields.emplace_back("");
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return fields;
}

bool parseNumber(const std::string& field, double& value) {
  if (field.empty()) return false;
  const char* begin = field.c_str();
  char* end = nullptr;
  errno = 0;
  value = std::strtod(begin, &end);
  if (end != begin + field.size()) return false;
  // Overflow to ±HUGE_VAL is reported as not a number; underflow to 0 is fine.
  if (errno == ERANGE && std::isinf(value)) return false;
  return true;
}

}  // namespace

Table readTable(std::istream& in, const std::string& name, const TableOptions& options) {
  Table table;
  std::string raw;
  int line = 0;
  std::size_t width = options.columns > 0 ? static_cast<std::size_t>(options.columns) : 0;
  while (std::getline(in, raw)) {
    ++line;
    if (line == 1 && raw.size() >= 3 && raw.compare(0, 3, "\xEF\xBB\xBF") == 0) raw.erase(0, 3);
    if (raw.find('\0') != std::string::npos) fail(name, line, "contains a NUL byte; not a text file");
    const std::size_t hash = raw.find('#');
    if (hash != std::string::npos) raw.erase(hash);
    const std::vector<std::string> fields = splitFields(raw);
    if (fields.empty()) continue;
    std::vector<double> row(fields.size());
    std::size_t bad = fields.size();
    for (std::size_t k = 0; k < fields.size(); ++k) {
      if (!parseNumber(fields[k], row[k])) {
        bad = k;
        break;
      }
    }
    if (bad < fields.size()) {
      bool any_empty = false;
      for (const auto& f : fields) any_empty = any_empty || f.empty();
      if (options.allow_header && !any_empty && table.rows.empty() && table.header.empty()) {
        table.header = fields;
        continue;
      }
      fail(name, line,
           fields[bad].empty() ? "empty field " + std::to_string(bad + 1)
                               : "field " + std::to_string(bad + 1) + " '" +
                                     fields[bad].substr(0, 40) + "' is not a number");
    }
    if (options.require_finite) {
      for (std::size_t k = 0; k < row.size(); ++k) {
        if (!std::isfinite(row[k])) {
          fail(name, line, "field " + std::to_string(k + 1) + " is not finite");
        }
      }
    }
    if (width == 0) width = row.size();
    if (row.size() != width) {
      fail(name, line, "expected " + std::to_string(width) + " numbers, found " +
                           std::to_string(row.size()));
    }
    table.rows.push_back(std::move(row));
    table.lines.push_back(line);
  }
  if (in.bad()) throw InvalidInput(name + ": read error");
  return table;
}

Table readTableFile(const std::string& path, const TableOptions& options) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InvalidInput(path + ": cannot open: " + std::strerror(errno));
  return readTable(in, path, options);
}

}  // namespace kdereg
