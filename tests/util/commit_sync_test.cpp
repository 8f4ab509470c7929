// util::commit_file's fsyncs: a power cut cannot be pulled in a test, so the
// call sequence is checked, in process (the trace hook) and as real system
// calls (strace of a child, where strace is installed).
#include <gtest/gtest.h>
#include <unistd.h>

#include <cctype>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "tests/support/temp_dirs.h"
#include "util/atomic_file.h"

namespace fs = std::filesystem;
using namespace auxft;

namespace {

std::vector<std::string> steps;

void record(const char* step, const fs::path& p) { steps.push_back(std::string(step) + " " + p.filename().string()); }

struct Traced {
  Traced() {
    steps.clear();
    util::set_sync_trace(record);
  }
  ~Traced() { util::set_sync_trace(nullptr); }
};

std::string tmp_name(const char* file) { return std::string(file) + ".tmp." + std::to_string(::getpid()); }

}  // namespace

TEST(CommitSync, DurableWriteFsyncsTheFileBeforeTheRenameAndTheFolderAfter) {
  const fs::path dir = auxft::testing::fresh_process_temp_dir("commit_sync") / "sub";
  Traced t;
  util::write_file_atomic(dir / "a.bin", "bytes");
  EXPECT_EQ(steps, (std::vector<std::string>{"fsync-file " + tmp_name("a.bin"), "rename a.bin", "fsync-dir sub"}));
}

TEST(CommitSync, RegenerableOutputsOnlyRename) {
  const fs::path dir = auxft::testing::fresh_process_temp_dir("commit_sync_fast");
  Traced t;
  EXPECT_TRUE(util::write_file_if_changed(dir / "b.txt", "x"));
  const fs::path tmp = util::temp_path_for(dir / "c.txt");
  std::ofstream(tmp) << "y";
  util::commit_file(tmp, dir / "c.txt", util::Sync::rename_only);
  EXPECT_EQ(steps, (std::vector<std::string>{"rename b.txt", "rename c.txt"}));
}

// Run by the next test under strace.
TEST(CommitSync, DISABLED_ChildWritesOne) {
  const char* out = std::getenv("AUXFT_SYNC_CHILD_OUT");
  ASSERT_TRUE(out);
  util::write_file_atomic(out, "payload");
}

TEST(CommitSync, RealSystemCallsAreFsyncRenameFsyncInThatOrder) {
  if (std::system("command -v strace >/dev/null 2>&1") != 0) GTEST_SKIP() << "strace not installed";
  const fs::path dir = auxft::testing::fresh_process_temp_dir("commit_sync_strace");
  const fs::path log = dir / "strace.txt";
  // LeakSanitizer cannot run under ptrace: the sanitizer build's child skips its leak check.
  const std::string cmd = "ASAN_OPTIONS=\"$ASAN_OPTIONS:detect_leaks=0\" AUXFT_SYNC_CHILD_OUT='" +
                          (dir / "out.bin").string() + "' strace -f -qq -o '" +
                          log.string() + "' -e trace=fsync,fdatasync,rename,renameat,renameat2 /proc/" +
                          std::to_string(::getpid()) +
                          "/exe --gtest_also_run_disabled_tests --gtest_filter=CommitSync.DISABLED_ChildWritesOne"
                          " >/dev/null 2>&1";
  const int rc = std::system(cmd.c_str());
  if (rc != 0 && !fs::exists(dir / "out.bin")) GTEST_SKIP() << "strace cannot trace here (ptrace refused?)";
  ASSERT_EQ(rc, 0);
  std::ifstream in(log);
  std::vector<std::string> calls;
  for (std::string line; std::getline(in, line);) {
    // "<pid>  fsync(3) = 0" / "<pid>  rename(\"a\", \"b\") = 0": the word before '('.
    const size_t paren = line.find('(');
    if (paren == std::string::npos) continue;
    size_t start = paren;
    while (start > 0 && (std::isalnum(static_cast<unsigned char>(line[start - 1])) || line[start - 1] == '_')) --start;
    const std::string name = line.substr(start, paren - start);
    if (name.rfind("rename", 0) == 0) {
      ASSERT_NE(line.find("out.bin"), std::string::npos) << line;
    }
    calls.push_back(name.rfind("rename", 0) == 0 ? "rename" : name);
  }
  EXPECT_EQ(calls, (std::vector<std::string>{"fsync", "rename", "fsync"}));
}
