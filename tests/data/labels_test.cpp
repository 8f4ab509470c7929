// YOLO label files: parsing, errors naming file:line, lenient counting.
#include "data/labels.h"

#include <gtest/gtest.h>

#include "data/files.h"
#include "tests/support/data_test_util.h"
#include "tests/support/error_message.h"

namespace auxft::data {
namespace {

using testing::fresh_dir;
using testing::write_newline_free_file;
using testing::write_text;

TEST(Labels, ParsesBoxesSkipsBlankLinesAndDropsDuplicates) {
  const auto dir = fresh_dir();
  write_text(dir / "a.txt", "0 0.5 0.5 0.25 0.125\n\n  3 0.1 0.2 0.05 0.1  \r\n0 0.5 0.5 0.25 0.125\n");
  LabelStats st;
  const auto boxes = read_label_file((dir / "a.txt").string(), {}, st);
  ASSERT_EQ(boxes.size(), 2u);
  EXPECT_EQ(boxes[0], (Box{0, 0.5f, 0.5f, 0.25f, 0.125f}));
  EXPECT_EQ(boxes[1], (Box{3, 0.1f, 0.2f, 0.05f, 0.1f}));
  EXPECT_EQ(st.duplicates, 1);
  EXPECT_EQ(st.boxes, 2);
  EXPECT_EQ(st.files, 1);
}

TEST(Labels, PolygonRowBecomesItsBoundingBox) {
  Box b;
  ASSERT_TRUE(parse_label_line("2 0.1 0.2 0.5 0.2 0.3 0.6", -1, b));
  EXPECT_EQ(b.cls, 2);
  EXPECT_FLOAT_EQ(b.cx, 0.3f);
  EXPECT_FLOAT_EQ(b.cy, 0.4f);
  EXPECT_FLOAT_EQ(b.w, 0.4f);
  EXPECT_FLOAT_EQ(b.h, 0.4f);
}

TEST(Labels, MissingFileMeansNoBoxes) {
  const auto dir = fresh_dir();
  LabelStats st;
  EXPECT_TRUE(read_label_file((dir / "none.txt").string(), {}, st).empty());
  EXPECT_EQ(st.missing, 1);
  EXPECT_EQ(st.files, 0);
}

// Each malformed line must name file and line, and say why.
TEST(Labels, BadLineIsAnErrorNamingFileAndLine) {
  const auto dir = fresh_dir();
  const struct {
    const char* line;
    const char* why;
  } cases[] = {
      {"0 0.5 0.5 0.25", "got 4 value(s)"},
      {"x 0.5 0.5 0.25 0.2", "bad class id 'x'"},
      {"1.5 0.5 0.5 0.25 0.2", "must be an integer"},
      {"-1 0.5 0.5 0.25 0.2", "must be an integer >= 0"},
      {"0 0.5 abc 0.25 0.2", "bad cy 'abc'"},
      {"0 0.5 0.5 1.25 0.2", "w 1.25 is outside [0, 1]"},
      {"0 0.5 nan 0.25 0.2", "bad cy 'nan'"},
      {"7 0.5 0.5 0.25 0.2", "class id 7 >= number of classes 5"},
      {"0 0.1 0.2 0.3 0.4 0.5 0.6 0.7", "polygon"},
  };
  for (const auto& c : cases) {
    const auto path = dir / "bad.txt";
    write_text(path, std::string("0 0.5 0.5 0.1 0.1\n\n") + c.line + "\n");
    LabelOptions opt;
    opt.num_classes = 5;
    LabelStats st;
    try {
      read_label_file(path.string(), opt, st);
      ADD_FAILURE() << "no error for '" << c.line << "'";
    } catch (const DataError& e) {
      const std::string msg = e.what();
      EXPECT_NE(msg.find(path.string() + ":3: "), std::string::npos) << msg;
      EXPECT_NE(msg.find(c.why), std::string::npos) << msg;
    }
  }
}

TEST(Labels, LenientModeSkipsAndCountsBadLines) {
  const auto dir = fresh_dir();
  write_text(dir / "l.txt", "0 0.5 0.5 0.1 0.1\nfoo\n1 0.5 0.5 0.1\n2 0.2 0.2 0.1 0.1\n");
  LabelOptions opt;
  opt.lenient = true;
  opt.max_warnings = 1;
  LabelStats st;
  const auto boxes = read_label_file((dir / "l.txt").string(), opt, st);
  ASSERT_EQ(boxes.size(), 2u);
  EXPECT_EQ(boxes[1].cls, 2);
  EXPECT_EQ(st.bad_lines, 2);
  EXPECT_EQ(st.warnings_printed, 1);
}

TEST(Labels, TinyOverrunIsClampedLargerIsNot) {
  Box b;
  ASSERT_TRUE(parse_label_line("0 1.0000004 0.5 0.2 0.2", -1, b));
  EXPECT_EQ(b.cx, 1.0f);
  EXPECT_THROW(parse_label_line("0 1.001 0.5 0.2 0.2", -1, b), DataError);
}

TEST(Labels, FormatsLikePythonStrFloat) {
  EXPECT_EQ(format_label_line(3, 0.5, 0.25, 1.0, 0.1), "3 0.5 0.25 1.0 0.1\n");
  EXPECT_EQ(format_label_line(0, 0.0, 1e-05, 0.3, 0.7), "0 0.0 1e-05 0.3 0.7\n");
  // A float Box prints the float's shortest form, not the widened double.
  EXPECT_EQ(format_labels({Box{1, 0.1f, 0.2f, 0.3f, 0.4f}}), "1 0.1 0.2 0.3 0.4\n");
}

TEST(Labels, LabelPathSubstitutesTheLastImagesFolder) {
  EXPECT_EQ(label_path_for("/d/images/train/a.jpg").string(), "/d/labels/train/a.txt");
  EXPECT_EQ(label_path_for("/images/x/images/b.PNG").string(), "/images/x/labels/b.txt");
  EXPECT_EQ(label_path_for("/d/pics/c.jpeg").string(), "/d/pics/c.txt");
  EXPECT_EQ(label_path_for("images/d.jpg").string(), "labels/d.txt");
}

// Issue 15 item 1: bounds on a label file, each naming file:line and the limit.
std::string label_error(const fs::path& path, const LabelOptions& opt) {
  LabelStats st;
  return auxft::testing::error_message<DataError>([&] { read_label_file(path.string(), opt, st); });
}

TEST(LabelBounds, LineOverTheLimitIsRefusedEvenWhenLenient) {
  const auto dir = fresh_dir();
  LabelOptions opt;
  opt.max_line_bytes = 32;
  opt.lenient = true;
  write_text(dir / "long.txt", "0 0.5 0.5 0.1 0.1\n0 " + std::string(40, '5') + "\n");
  const std::string msg = label_error(dir / "long.txt", opt);
  EXPECT_NE(msg.find((dir / "long.txt").string() + ":2: line longer than 32 bytes (limit max_line_bytes)"),
            std::string::npos)
      << msg;
  // Exactly at the limit is a normal (here: malformed, skipped) line.
  write_text(dir / "ok.txt", "0 0.5 0.5 0.1 0.1\n" + std::string(32, 'x') + "\n");
  EXPECT_EQ(label_error(dir / "ok.txt", opt), "");
}

TEST(LabelBounds, NewlineFreeHugeFileStopsAtTheLimit) {
  const auto dir = fresh_dir();
  write_newline_free_file(dir / "huge.txt", 8, '0');  // 8 MiB, default limit 1 MiB
  const std::string msg = label_error(dir / "huge.txt", {});
  EXPECT_NE(msg.find("huge.txt:1: line longer than 1048576 bytes"), std::string::npos) << msg;
}

TEST(LabelBounds, MoreRowsThanTheLimitCountingMalformedOnes) {
  const auto dir = fresh_dir();
  LabelOptions opt;
  opt.max_rows = 3;
  opt.lenient = true;
  opt.max_warnings = 0;
  // Blank lines are not rows; the bad row on line 4 is one.
  write_text(dir / "rows.txt", "0 0.1 0.1 0.1 0.1\n\n0 0.2 0.2 0.1 0.1\nbad\n0 0.3 0.3 0.1 0.1\n");
  const std::string msg = label_error(dir / "rows.txt", opt);
  EXPECT_NE(msg.find("rows.txt:5: more than 3 rows (limit max_rows)"), std::string::npos) << msg;
  opt.max_rows = 4;
  EXPECT_EQ(label_error(dir / "rows.txt", opt), "");
}

TEST(LabelBounds, HugeClassIdIsRefusedWithoutNumClasses) {
  Box b;
  ASSERT_TRUE(parse_label_line("1048576 0.5 0.5 0.1 0.1", -1, b));
  EXPECT_EQ(b.cls, 1048576);
  try {
    parse_label_line("1e300 0.5 0.5 0.1 0.1", -1, b);
    FAIL() << "no error";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("class id 1e300 > 1048576 (limit on class ids)"), std::string::npos)
        << e.what();
  }
  EXPECT_THROW(parse_label_line("inf 0.5 0.5 0.1 0.1", -1, b), DataError);
  EXPECT_THROW(parse_label_line("0 0.5 0.5 0.1 -inf", -1, b), DataError);
}

TEST(LabelBounds, ControlBytesInABadTokenAreEscapedInTheMessage) {
  Box b;
  try {
    parse_label_line("\x1b[2J 0.5 0.5 0.1 0.1", -1, b);
    FAIL() << "no error";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("bad class id '\\x1b[2J'"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace auxft::data
