// util::write_file_atomic on a full and on a read-only filesystem (issue 15
// item 5): the error names the file and says why in errno's words, the old
// file stays byte for byte, and no temp file is left behind.
#include <gtest/gtest.h>

#include <cerrno>
#include <string>
#include <string_view>
#include <vector>

#include "tests/support/small_fs.h"
#include "util/atomic_file.h"
#include "util/write_error.h"

namespace {

namespace fs = std::filesystem;
using auxft::testing::read_bytes;
using auxft::testing::SmallFs;
using auxft::testing::temp_files_under;

std::string error_of(const fs::path& p, std::string_view bytes) {
  try {
    auxft::util::write_file_atomic(p, bytes);
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

TEST(WriteError, NamesTheFileInErrnosWords) {
  EXPECT_EQ(auxft::util::write_error_message("out/a.bin", ENOSPC), "no space left on device writing out/a.bin");
  EXPECT_EQ(auxft::util::write_error_message("/x/y", EROFS), "read-only file system writing /x/y");
  EXPECT_EQ(auxft::util::write_error_message("/x/y", EACCES), "permission denied writing /x/y");
}

TEST(AtomicFileDisk, FullDiskKeepsTheOldFileAndLeavesNoTemp) {
  SmallFs small("auxft_disk_atomic", 256);
  AUXFT_REQUIRE_SMALL_FS(small);
  const fs::path p = small.dir() / "sub" / "data.bin";
  const std::string good(40 * 1024, 'g');
  auxft::util::write_file_atomic(p, good);
  ASSERT_TRUE(small.fill_leaving(16));
  const std::string bigger(64 * 1024, 'n');  // 16 KiB fit, then the disk is full mid-write
  EXPECT_EQ(error_of(p, bigger), "no space left on device writing " + p.string());
  EXPECT_EQ(read_bytes(p), good);
  EXPECT_TRUE(temp_files_under(small.dir()).empty());
  // The space the failed write took is given back: a file that fits still goes in.
  EXPECT_EQ(error_of(p, std::string(8 * 1024, 's')), "");
  EXPECT_EQ(read_bytes(p), std::string(8 * 1024, 's'));
}

TEST(AtomicFileDisk, FullDiskInAPartsWrite) {
  SmallFs small("auxft_disk_parts", 256);
  AUXFT_REQUIRE_SMALL_FS(small);
  const fs::path p = small.dir() / "t.safetensors";
  ASSERT_TRUE(small.fill_leaving(32));
  const std::string head(8 * 1024, 'h'), body(64 * 1024, 'b');
  const std::vector<std::string_view> parts{head, body, head};
  try {
    auxft::util::write_file_atomic_parts(p, parts);
    ADD_FAILURE() << "a 80 KiB write into 32 KiB succeeded";
  } catch (const std::exception& e) {
    EXPECT_EQ(std::string(e.what()), "no space left on device writing " + p.string());
  }
  EXPECT_FALSE(fs::exists(p));
  EXPECT_TRUE(temp_files_under(small.dir()).empty());
  small.remove_filler();
  auxft::util::write_file_atomic_parts(p, parts);
  EXPECT_EQ(read_bytes(p), head + body + head);
}

TEST(AtomicFileDisk, FullDiskWhenCreatingTheFolder) {
  SmallFs small("auxft_disk_mkdir", 64);
  AUXFT_REQUIRE_SMALL_FS(small);
  ASSERT_TRUE(small.fill_leaving(0));
  // tmpfs refuses a new folder with ENOSPC once no page is left.
  const fs::path p = small.dir() / "new" / "deeper" / "f.txt";
  const std::string e = error_of(p, "x");
  EXPECT_NE(e.find(" writing " + p.string()), std::string::npos) << e;
  EXPECT_FALSE(fs::exists(p));
  EXPECT_TRUE(temp_files_under(small.dir()).empty());
}

TEST(AtomicFileDisk, ReadOnlyFilesystemKeepsTheOldFile) {
  SmallFs small("auxft_disk_ro", 256);
  AUXFT_REQUIRE_SMALL_FS(small);
  const fs::path p = small.dir() / "keep.txt", q = small.dir() / "sub" / "new.txt";
  auxft::util::write_file_atomic(p, "old\n");
  ASSERT_TRUE(small.set_read_only(true)) << std::strerror(errno);
  EXPECT_EQ(error_of(p, "new\n"), "read-only file system writing " + p.string());
  EXPECT_EQ(error_of(q, "new\n"), "read-only file system writing " + q.string());
  EXPECT_EQ(read_bytes(p), "old\n");
  EXPECT_TRUE(temp_files_under(small.dir()).empty());
  ASSERT_TRUE(small.set_read_only(false));
  EXPECT_EQ(error_of(p, "new\n"), "");
  EXPECT_EQ(read_bytes(p), "new\n");
}

TEST(AtomicFileDisk, IfChangedOnAFullDiskWritesNothingWhenTheBytesAreTheSame) {
  SmallFs small("auxft_disk_same", 128);
  AUXFT_REQUIRE_SMALL_FS(small);
  const fs::path p = small.dir() / "labels.txt";
  auxft::util::write_file_atomic(p, "0 0.5 0.5 0.1 0.1\n");
  ASSERT_TRUE(small.fill_leaving(0));
  // A rerun of a dataset builder on a full disk: the same bytes need no space.
  EXPECT_FALSE(auxft::util::write_file_if_changed(p, "0 0.5 0.5 0.1 0.1\n"));
  EXPECT_THROW(auxft::util::write_file_if_changed(p, std::string(64 * 1024, 'x')), std::runtime_error);
  EXPECT_EQ(read_bytes(p), "0 0.5 0.5 0.1 0.1\n");
}

}  // namespace
