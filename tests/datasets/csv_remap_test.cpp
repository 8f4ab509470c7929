// Streaming CSV reader, the class remap table and the progress bar.
#include <gtest/gtest.h>

#include "datasets/csv.h"
#include "data/files.h"
#include "util/progress.h"
#include "datasets/remap.h"
#include "tests/support/data_test_util.h"

namespace auxft::datasets {
namespace {

using data::DataError;
namespace fs = std::filesystem;

using data::testing::fresh_dir;
using data::testing::write_text;

TEST(Csv, QuotesEmbeddedCommasNewlinesCrlfAndBom) {
  const auto dir = fresh_dir();
  write_text(dir / "a.csv",
             "\xEF\xBB\xBFh1,h2,h3\r\n"
             "plain,\"with, comma\",\"say \"\"hi\"\"\"\r\n"
             "\n"
             "\"two\nlines\",,end\n"
             "last,row,x");
  CsvReader csv((dir / "a.csv").string());
  std::vector<std::string> row;
  ASSERT_TRUE(csv.next(row));
  EXPECT_EQ(row, (std::vector<std::string>{"h1", "h2", "h3"}));
  EXPECT_EQ(CsvReader::find_column(row, "h3"), 2);
  EXPECT_EQ(CsvReader::find_column(row, "nope"), -1);
  ASSERT_TRUE(csv.next(row));
  EXPECT_EQ(row, (std::vector<std::string>{"plain", "with, comma", "say \"hi\""}));
  EXPECT_EQ(csv.line(), 2);
  ASSERT_TRUE(csv.next(row));
  EXPECT_EQ(row, (std::vector<std::string>{"two\nlines", "", "end"}));
  EXPECT_EQ(csv.line(), 4);  // the record starts on line 4 (line 3 is blank)
  ASSERT_TRUE(csv.next(row));
  EXPECT_EQ(row, (std::vector<std::string>{"last", "row", "x"}));
  EXPECT_EQ(csv.line(), 6);
  EXPECT_FALSE(csv.next(row));
  EXPECT_EQ(csv.bytes_read(), csv.file_size() + 1);  // +1: the missing final newline is counted
}

TEST(Csv, UnterminatedQuoteNamesTheRecordLine) {
  const auto dir = fresh_dir();
  write_text(dir / "b.csv", "a,b\n1,\"open\n2,3\n");
  CsvReader csv((dir / "b.csv").string());
  std::vector<std::string> row;
  ASSERT_TRUE(csv.next(row));
  try {
    csv.next(row);
    FAIL() << "no error";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("b.csv:2: unterminated quoted field"), std::string::npos) << e.what();
  }
}

TEST(Remap, ProjectTableHas56NamesOnto31Classes) {
  const ClassRemap r = ClassRemap::load(find_table(kRemapTableName));
  EXPECT_EQ(r.entries().size(), 56u);  // 57 lines with the header (some docs say 57 names)
  ASSERT_EQ(r.num_classes(), 31);
  EXPECT_EQ(r.names()[0], "bottle");
  EXPECT_EQ(r.names()[19], "boot");
  EXPECT_EQ(r.names()[30], "spray");
  ASSERT_NE(r.find("Coffee cup"), nullptr);
  EXPECT_EQ(r.find("Coffee cup")->target_id, 3);
  ASSERT_NE(r.find("Volleyball (Ball)"), nullptr);
  EXPECT_EQ(r.find("Volleyball (Ball)")->target_id, 11);
  ASSERT_NE(r.find("Kitchen & dining room table"), nullptr);
  EXPECT_EQ(r.find("Kitchen & dining room table")->target_class, "table");
  EXPECT_EQ(r.find("Traffic cone"), nullptr);
  EXPECT_EQ(r.find("coffee cup"), nullptr);  // exact match only
}

TEST(Remap, TheCommittedCopyEqualsTheSharedTable) {
  const std::string shared = std::string(AUXFT_SOURCE_DIR) + "/../shared/data/openimages_auxft31.csv";
  if (!fs::exists(shared)) GTEST_SKIP() << "no shared/ next to the checkout";
  EXPECT_EQ(data::testing::read_text(shared), data::testing::read_text(find_table(kRemapTableName)));
}

TEST(Remap, MalformedTablesAreRejectedWithTheLine) {
  const auto dir = fresh_dir();
  const struct {
    const char* body;
    const char* expect;
  } cases[] = {
      {"\"Mug\",mug,x\n", ":2: bad target_id 'x'"},
      {"\"Mug\",mug,0\n\"Mug\",mug,0\n", ":3: duplicate display name 'Mug'"},
      {"\"Mug\",mug,0\n\"Cup\",cup,0\n", ":3: id 0 is both 'mug' and 'cup'"},
      {"\"Mug\",mug,1\n", "ids are not 0..N-1"},
      {"\"Mug\",mug\n", ":2: expected 3 fields"},
  };
  for (const auto& c : cases) {
    write_text(dir / "r.csv", std::string("openimages_display_name,target_class,target_id\n") + c.body);
    try {
      ClassRemap::load((dir / "r.csv").string());
      ADD_FAILURE() << "accepted: " << c.body;
    } catch (const DataError& e) {
      EXPECT_NE(std::string(e.what()).find(c.expect), std::string::npos) << e.what();
    }
  }
}

TEST(Remap, FindTableHonoursTheEnvironmentAndListsWhatItTried) {
  const auto dir = fresh_dir();
  write_text(dir / "custom.csv", "x");
  setenv("AUXFT_TABLES_DIR", dir.c_str(), 1);
  EXPECT_EQ(find_table("custom.csv"), (dir / "custom.csv").string());
  try {
    find_table("no_such_table.csv");
    ADD_FAILURE();
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find((dir / "no_such_table.csv").string()), std::string::npos) << e.what();
  }
  unsetenv("AUXFT_TABLES_DIR");
}

TEST(Progress, FormatsDurationsAmountsAndTheBar) {
  EXPECT_EQ(Progress::format_duration(0), "00:00");
  EXPECT_EQ(Progress::format_duration(75.4), "01:15");
  EXPECT_EQ(Progress::format_duration(3723), "1:02:03");
  EXPECT_EQ(Progress::format_duration(-1), "?");
  EXPECT_EQ(Progress::format_amount(999, "B"), "999B");
  EXPECT_EQ(Progress::format_amount(1536, "B"), "1.5K");
  EXPECT_EQ(Progress::format_amount(2.5 * 1024 * 1024 * 1024, "B"), "2.5G");
  EXPECT_EQ(Progress::format_amount(42, ""), "42");
  Progress bar("import", 200, "", nullptr);  // no output stream: render() only
  bar.update(50);
  const std::string line = bar.render();
  EXPECT_NE(line.find("import:  25% |#####               | 50/200 ["), std::string::npos) << line;
  EXPECT_GT(bar.rate(), 0);
  EXPECT_GE(bar.eta_s(), 0);
  Progress unknown("scan", 0, "", nullptr);
  unknown.update(7);
  EXPECT_NE(unknown.render().find("scan: 7 ["), std::string::npos) << unknown.render();
  EXPECT_LT(unknown.eta_s(), 0);
}

}  // namespace
}  // namespace auxft::datasets
