// SPDX-License-Identifier: BSD-3-Clause
// libFuzzer target: arbitrary bytes into the numeric table parser. It must either return a table
// whose rows all have the same width and whose line numbers increase, or throw InvalidInput.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <sstream>
#include <string>

#include "kdereg/errors.h"
#include "kdereg/table_reader.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  kdereg::TableOptions options;
  options.columns = data[0] % 8;  // 0 = any width
  options.allow_header = (data[0] & 8) != 0;
  options.require_finite = (data[0] & 16) != 0;
  std::istringstream in(std::string(reinterpret_cast<const char*>(data + 1), size - 1));
  try {
    const kdereg::Table t = kdereg::readTable(in, "fuzz", options);
    if (t.rows.size() != t.lines.size()) std::abort();
    for (std::size_t i = 0; i < t.rows.size(); ++i) {
      if (t.rows[i].empty() || t.rows[i].size() != t.rows[0].size()) std::abort();
      if (options.columns > 0 && t.rows[i].size() != static_cast<std::size_t>(options.columns)) std::abort();
      if (i > 0 && t.lines[i] <= t.lines[i - 1]) std::abort();
    }
  } catch (const kdereg::InvalidInput&) {
  }
  return 0;
}
