// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/// \file table_reader.h
/// \brief Numeric text tables (point pairs, poses, markers, correspondences) with file:line errors.

#include <istream>
#include <string>
#include <vector>

namespace kdereg {

/// \brief A parsed numeric table: one row of numbers per data line.
struct Table {
  std::vector<std::vector<double>> rows;  ///< numbers of each data row
  std::vector<int> lines;                 ///< 1-based source line of each row
  std::vector<std::string> header;        ///< column names, if the first data line was a header
};

/// \brief Options of readTable().
struct TableOptions {
  /// Required numbers per row; 0 accepts any count ≥ 1, but every row must have the same count.
  int columns = 0;
  /// Accept one header line (first non-comment line whose fields are not all numbers).
  bool allow_header = true;
  /// Reject NaN and infinite values (a "nan" field is then an error naming file and line).
  bool require_finite = false;
};

/// \brief Parses a table from a stream. Fields are separated by commas, spaces or tabs (runs of
/// blanks count as one separator; around a comma blanks are ignored); `#` starts a comment to the
/// end of the line; blank lines are skipped; a UTF-8 byte-order mark and CR line ends are accepted.
/// \param[in] in      the text
/// \param[in] name    file name used in error messages
/// \param[in] options column count, header and finiteness rules
/// \throws InvalidInput "name:line: ..." on a non-numeric field, a wrong column count, an empty
///         field between commas, or (if required) a non-finite number
Table readTable(std::istream& in, const std::string& name, const TableOptions& options = {});

/// \brief readTable() on a file.
/// \throws InvalidInput if the file cannot be opened or read, or is malformed
Table readTableFile(const std::string& path, const TableOptions& options = {});

}  // namespace kdereg
