// SPDX-License-Identifier: BSD-3-Clause
#include <gtest/gtest.h>

#include <sstream>

#include "kdereg/errors.h"
#include "kdereg/table_reader.h"

namespace kdereg {
namespace {

Table parse(const std::string& text, TableOptions o = {}) {
  std::istringstream in(text);
  return readTable(in, "t.txt", o);
}

std::string errorOf(const std::string& text, TableOptions o = {}) {
  try {
    parse(text, o);
  } catch (const InvalidInput& e) {
    return e.what();
  }
  return "";
}

TEST(TableReader, AcceptsCommasBlanksTabsCommentsAndAHeader) {
  const Table t = parse("\xEF\xBB\xBF# pairs\ncx,cy,cz,rx,ry,rz\n1, 2,3 ,4,5,6\r\n\n7\t8 9  10 11 12 # c\n");
  ASSERT_EQ(t.rows.size(), 2u);
  EXPECT_EQ(t.header.size(), 6u);
  EXPECT_EQ(t.rows[1][5], 12.0);
  EXPECT_EQ(t.lines[0], 3);
  EXPECT_EQ(t.lines[1], 5);
}

TEST(TableReader, ErrorsNameTheLineAndTheProblem) {
  TableOptions six;
  six.columns = 6;
  EXPECT_EQ(errorOf("1 2 3 4 5 6\n1 2 3 4 5\n", six), "t.txt:2: expected 6 numbers, found 5");
  EXPECT_EQ(errorOf("1 2 3\n1 x 3\n"), "t.txt:2: field 2 'x' is not a number");
  EXPECT_EQ(errorOf("1,,3\n"), "t.txt:1: empty field 2");
  EXPECT_EQ(errorOf("a b\nc d\n"), "t.txt:2: field 1 'c' is not a number");
  EXPECT_EQ(errorOf("1 1e999 3\n", TableOptions{0, false, false}), "t.txt:1: field 2 '1e999' is not a number");
  TableOptions finite;
  finite.require_finite = true;
  EXPECT_EQ(errorOf("1 nan 3\n", finite), "t.txt:1: field 2 is not finite");
  EXPECT_NE(errorOf(std::string("1 2\0 3\n", 7)).find("NUL"), std::string::npos);
  EXPECT_THROW(readTableFile("/nonexistent/file.txt"), InvalidInput);
}

TEST(TableReader, EmptyInputGivesNoRows) {
  EXPECT_TRUE(parse("").rows.empty());
  EXPECT_TRUE(parse("# only a comment\n\n").rows.empty());
}

}  // namespace
}  // namespace kdereg
