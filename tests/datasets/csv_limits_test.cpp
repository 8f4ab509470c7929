// CsvReader bounds (issue 15 item 1): each refusal names file:line, the limit
// and its value, and happens while reading (a long line is not slurped).
#include <gtest/gtest.h>

#include <chrono>
#include <fstream>
#include <string>
#include <vector>

#include "data/files.h"
#include "datasets/csv.h"
#include "tests/support/data_test_util.h"
#include "tests/support/error_message.h"

namespace auxft::datasets {
namespace {

using data::DataError;
using data::testing::fresh_dir;
using data::testing::write_newline_free_file;
using data::testing::write_text;

// The message of the DataError thrown while reading every record of `path`.
std::string read_all_error(const std::string& path, const CsvLimits& limits) {
  return auxft::testing::error_message<DataError>([&] {
    CsvReader csv(path, limits);
    std::vector<std::string> row;
    while (csv.next(row)) {
    }
  });
}

TEST(CsvLimits, LineOverTheLimitNamesFileLineAndLimit) {
  const auto dir = fresh_dir();
  CsvLimits lim;
  lim.max_line_bytes = 16;
  write_text(dir / "a.csv", "h1,h2\n0123456789,12345\n" + std::string(17, 'x') + "\n");
  const std::string msg = read_all_error((dir / "a.csv").string(), lim);
  EXPECT_NE(msg.find("a.csv:3: line longer than 16 bytes (limit max_line_bytes)"), std::string::npos) << msg;
}

TEST(CsvLimits, LineExactlyAtTheLimitIsRead) {
  const auto dir = fresh_dir();
  CsvLimits lim;
  lim.max_line_bytes = 16;
  const std::string line16 = "0123456789,abcde";  // 16 bytes
  write_text(dir / "a.csv", line16 + "\n" + line16);  // the last one without a newline
  CsvReader csv((dir / "a.csv").string(), lim);
  std::vector<std::string> row;
  ASSERT_TRUE(csv.next(row));
  EXPECT_EQ(row, (std::vector<std::string>{"0123456789", "abcde"}));
  ASSERT_TRUE(csv.next(row));
  EXPECT_EQ(row, (std::vector<std::string>{"0123456789", "abcde"}));
  EXPECT_FALSE(csv.next(row));
  // One byte more, without a final newline, is over.
  write_text(dir / "b.csv", line16 + "x");
  EXPECT_NE(read_all_error((dir / "b.csv").string(), lim).find("b.csv:1: line longer than 16"), std::string::npos);
}

TEST(CsvLimits, HugeLineWithoutNewlineIsRefusedQuicklyWithTheDefaultLimit) {
  // 64 MiB, no newline: with the default 1 MiB bound the reader stops at the
  // first MiB instead of growing a 64 MiB string.
  const auto dir = fresh_dir();
  write_newline_free_file(dir / "big.csv", 64, 'a');
  const auto t0 = std::chrono::steady_clock::now();
  const std::string msg = read_all_error((dir / "big.csv").string(), {});
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_NE(msg.find("big.csv:1: line longer than 1048576 bytes"), std::string::npos) << msg;
  EXPECT_LT(s, 5.0);
}

TEST(CsvLimits, FieldOverTheLimitNamesTheFieldAndTheRecordLine) {
  const auto dir = fresh_dir();
  CsvLimits lim;
  lim.max_field_bytes = 8;
  write_text(dir / "f.csv", "a,b\n12345678,x\nok,123456789\n");
  const std::string msg = read_all_error((dir / "f.csv").string(), lim);
  EXPECT_NE(msg.find("f.csv:3: field 2 longer than 8 bytes (limit max_field_bytes)"), std::string::npos) << msg;
}

TEST(CsvLimits, QuotedFieldSpanningLinesCountsTowardsTheFieldLimit) {
  // Every physical line is short, the field they make is not: the record's
  // first line is named.
  const auto dir = fresh_dir();
  CsvLimits lim;
  lim.max_field_bytes = 10;
  write_text(dir / "q.csv", "a\n\"abc\ndef\nghi\njkl\"\n");
  const std::string msg = read_all_error((dir / "q.csv").string(), lim);
  EXPECT_NE(msg.find("q.csv:2: field 1 longer than 10 bytes"), std::string::npos) << msg;
}

TEST(CsvLimits, TooManyFieldsInARecord) {
  const auto dir = fresh_dir();
  CsvLimits lim;
  lim.max_fields = 4;
  write_text(dir / "n.csv", "a,b,c,d\n,,,,\n");
  const std::string msg = read_all_error((dir / "n.csv").string(), lim);
  EXPECT_NE(msg.find("n.csv:2: more than 4 fields in one record (limit max_fields)"), std::string::npos) << msg;
}

TEST(CsvLimits, TooManyRecords) {
  const auto dir = fresh_dir();
  CsvLimits lim;
  lim.max_records = 3;
  write_text(dir / "r.csv", "h\n1\n\n2\n3\n");  // the blank line is not a record
  const std::string msg = read_all_error((dir / "r.csv").string(), lim);
  EXPECT_NE(msg.find("r.csv:5: more than 3 records (limit max_records)"), std::string::npos) << msg;
}

}  // namespace
}  // namespace auxft::datasets
