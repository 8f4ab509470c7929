// util::printable and util::safe_file_component (issue 15 item 7): names with
// control characters must not reach a terminal or a file name raw.
#include "util/printable.h"

#include <gtest/gtest.h>

#include <string>

using auxft::util::printable;
using auxft::util::safe_file_component;

TEST(Printable, KeepsPlainTextAndUtf8) {
  EXPECT_EQ(printable("person"), "person");
  EXPECT_EQ(printable("caf\xc3\xa9 mug"), "caf\xc3\xa9 mug");
  EXPECT_EQ(printable(""), "");
}

TEST(Printable, EscapesEveryControlByteAsHex) {
  EXPECT_EQ(printable("a\x1b[2Jb"), "a\\x1b[2Jb");
  EXPECT_EQ(printable("line\nnext\r\t"), "line\\x0anext\\x0d\\x09");
  EXPECT_EQ(printable("del\x7f"), "del\\x7f");
  EXPECT_EQ(printable(std::string("nul\0x", 5)), "nul\\x00x");
  for (int c = 0; c < 0x20; ++c) {
    const std::string out = printable(std::string(1, static_cast<char>(c)));
    ASSERT_EQ(out.size(), 4u) << c;
    for (char o : out) EXPECT_GE(static_cast<unsigned char>(o), 0x20) << c;
  }
}

TEST(Printable, EscapesTheBackslashSoTheFormIsUnambiguous) {
  // A literal "\x0a" in a name must not read like an escaped newline.
  EXPECT_EQ(printable("\\x0a"), "\\x5cx0a");
  EXPECT_NE(printable("\\x0a"), printable("\n"));
}

TEST(SafeFileComponent, ReplacesSeparatorsAndControlBytes) {
  EXPECT_EQ(safe_file_component("red mug"), "red mug");
  EXPECT_EQ(safe_file_component("../../etc/passwd"), "_.._.._etc_passwd");
  EXPECT_EQ(safe_file_component("a/b\\c"), "a_b_c");
  EXPECT_EQ(safe_file_component("bell\x07\nx"), "bell__x");
  EXPECT_EQ(safe_file_component(std::string("a\0b", 3)), "a_b");
}

TEST(SafeFileComponent, NoHiddenNoDotNamesNoEmpty) {
  EXPECT_EQ(safe_file_component("."), "_.");
  EXPECT_EQ(safe_file_component(".."), "_..");
  EXPECT_EQ(safe_file_component(".hidden"), "_.hidden");
  EXPECT_EQ(safe_file_component(""), "_");
  EXPECT_EQ(safe_file_component("v1.2"), "v1.2");
}
