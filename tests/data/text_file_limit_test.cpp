// data::read_text_file (list files, manifests, JSON tables) reads a bounded
// amount (issue 15): a file over the limit is refused with its name, its size
// and the limit, before it is read when its size is known, and after at most
// limit + one chunk when it is not (a pipe, a device).
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "data/files.h"
#include "tests/support/error_message.h"
#include "tests/support/temp_dirs.h"

namespace {

namespace fs = std::filesystem;
using auxft::data::read_text_file;
using auxft::testing::error_message;

TEST(TextFileLimit, AtTheLimitIsReadOverItIsRefusedNamingTheFile) {
  const fs::path d = auxft::testing::process_temp_dir("text_file_limit");
  const fs::path f = d / "list.txt";
  std::ofstream(f, std::ios::binary) << "a.jpg\nb.jpg\n";  // 12 bytes
  EXPECT_EQ(read_text_file(f, 12), "a.jpg\nb.jpg\n");
  EXPECT_EQ(error_message([&] { read_text_file(f, 11); }),
            f.string() + ": file of 12 bytes exceeds the limit of 11 bytes for a text file");
}

TEST(TextFileLimit, TheDefaultIs64MiBCheckedBeforeReading) {
  EXPECT_EQ(auxft::data::kMaxTextFileBytes, 67108864u);
  const fs::path f = auxft::testing::process_temp_dir("text_file_limit") / "huge.txt";
  std::ofstream(f).close();
  fs::resize_file(f, (uint64_t{64} << 20) + 1);  // sparse: nothing is written
  EXPECT_EQ(error_message([&] { read_text_file(f); }),
            f.string() + ": file of 67108865 bytes exceeds the limit of 67108864 bytes (64 MiB) for a text file");
}

TEST(TextFileLimit, AFileOfUnknownSizeStopsAtTheLimit) {
  // /dev/zero never ends and has no size: without the bound it would fill the memory.
  EXPECT_EQ(error_message([] { read_text_file("/dev/zero", 1 << 20); }),
            "/dev/zero: file of more than 1048576 bytes exceeds the limit of 1048576 bytes (1 MiB) for a text file");
}

}  // namespace
