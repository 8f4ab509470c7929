// util/atomic_file: the one atomic-write protocol and its fault hook. The kill
// test re-executes this binary with AUXFT_FAULT_KILL_AT_RENAME set, so the
// child really dies by SIGKILL at the chosen rename.
#include "util/atomic_file.h"

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <csignal>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>

namespace fs = std::filesystem;
using namespace auxft;

namespace {

fs::path fresh_dir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("auxft_util_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

int count_entries(const fs::path& d) {
  int n = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator(d)) ++n;
  return n;
}

}  // namespace

TEST(AtomicFile, WritesAndReplacesWholeFilesLeavingNoTemp) {
  const fs::path d = fresh_dir("write");
  util::write_file_atomic(d / "sub" / "a.txt", "first");
  EXPECT_EQ(slurp(d / "sub" / "a.txt"), "first");
  util::write_file_atomic(d / "sub" / "a.txt", std::string(100000, 'x'));
  EXPECT_EQ(slurp(d / "sub" / "a.txt"), std::string(100000, 'x'));
  EXPECT_EQ(count_entries(d / "sub"), 1);
  fs::remove_all(d);
}

TEST(AtomicFile, FailureNamesTheFileAndLeavesTheOldOne) {
  const fs::path d = fresh_dir("fail");
  util::write_file_atomic(d / "a.txt", "old");
  // A directory where the target is: the rename must fail and say where.
  fs::create_directories(d / "b.txt" / "x");
  try {
    util::write_file_atomic(d / "b.txt", "new");
    FAIL() << "expected an error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("b.txt"), std::string::npos) << e.what();
  }
  EXPECT_EQ(slurp(d / "a.txt"), "old");
  EXPECT_FALSE(fs::exists(util::temp_path_for(d / "b.txt")));
  fs::remove_all(d);
}

// The skip-if-same variant the dataset builders use: a re-run with the same
// bytes leaves the file (and its mtime) alone and says so.
TEST(AtomicFile, WriteIfChangedSkipsIdenticalContent) {
  const fs::path d = fresh_dir("changed");
  const fs::path f = d / "sub" / "labels.txt";
  EXPECT_TRUE(util::write_file_if_changed(f, "0 0.5 0.5 0.1 0.1\n"));
  EXPECT_EQ(slurp(f), "0 0.5 0.5 0.1 0.1\n");
  const auto old_time = fs::file_time_type::clock::now() - std::chrono::hours(1);
  fs::last_write_time(f, old_time);
  EXPECT_FALSE(util::write_file_if_changed(f, "0 0.5 0.5 0.1 0.1\n"));
  EXPECT_EQ(fs::last_write_time(f), old_time);  // not rewritten
  EXPECT_TRUE(util::write_file_if_changed(f, "0 0.5 0.5 0.1 0.2\n"));  // same size, other bytes
  EXPECT_EQ(slurp(f), "0 0.5 0.5 0.1 0.2\n");
  EXPECT_TRUE(util::write_file_if_changed(f, ""));  // shorter
  EXPECT_EQ(slurp(f), "");
  EXPECT_FALSE(util::write_file_if_changed(f, ""));
  EXPECT_EQ(count_entries(d / "sub"), 1);
  fs::remove_all(d);
}

TEST(AtomicFile, ParsesTempNames) {
  int64_t pid = 0;
  EXPECT_TRUE(util::parse_temp_name("last.safetensors.tmp.1234", &pid));
  EXPECT_EQ(pid, 1234);
  EXPECT_FALSE(util::parse_temp_name("last.safetensors", &pid));
  EXPECT_FALSE(util::parse_temp_name("a.tmp.", &pid));
  EXPECT_FALSE(util::parse_temp_name("a.tmp.12x", &pid));
  EXPECT_FALSE(util::parse_temp_name("a.tmp.99999999999999999999", &pid));
  EXPECT_TRUE(util::parse_temp_name(".labels.txt.tmp.77.3", &pid));  // older dataset writers' form
  EXPECT_EQ(pid, 77);
  EXPECT_FALSE(util::parse_temp_name("a.tmp.77.", &pid));
  EXPECT_FALSE(util::parse_temp_name("a.tmp.77.x", &pid));
  EXPECT_FALSE(util::parse_temp_name("a.tmp..3", &pid));
}

TEST(AtomicFile, RemovesOnlyDeadWritersTempFiles) {
  const fs::path d = fresh_dir("stale");
  // A pid that cannot be alive: beyond the kernel's pid_max (4194304 at most).
  std::ofstream(d / "last.safetensors.tmp.99999999") << "stale";
  std::ofstream(d / ("live.safetensors.tmp." + std::to_string(::getpid()))) << "live";
  std::ofstream(d / "keep.txt") << "data";
  EXPECT_EQ(util::remove_stale_temp_files(d), 1);
  EXPECT_FALSE(fs::exists(d / "last.safetensors.tmp.99999999"));
  EXPECT_TRUE(fs::exists(d / ("live.safetensors.tmp." + std::to_string(::getpid()))));
  EXPECT_TRUE(fs::exists(d / "keep.txt"));
  EXPECT_EQ(util::remove_stale_temp_files(d / "missing"), 0);
  fs::remove_all(d);
}

// remove_stale_temp_files_of(path): only path's own dead temps go; another
// file's dead temp in the same folder (and a name that merely starts alike) stays.
TEST(AtomicFile, RemovesOnlyOneFilesDeadTemps) {
  const fs::path d = fresh_dir("stale_of");
  std::ofstream(d / "store.json.tmp.99999999") << "stale";
  std::ofstream(d / "store.json.tmp.99999998.3") << "stale, older form";
  std::ofstream(d / ("store.json.tmp." + std::to_string(::getpid()))) << "live";
  std::ofstream(d / "store.json2.tmp.99999999") << "another file's";
  std::ofstream(d / "other.json.tmp.99999999") << "another file's";
  EXPECT_EQ(util::remove_stale_temp_files_of(d / "store.json"), 2);
  EXPECT_FALSE(fs::exists(d / "store.json.tmp.99999999"));
  EXPECT_FALSE(fs::exists(d / "store.json.tmp.99999998.3"));
  EXPECT_TRUE(fs::exists(d / ("store.json.tmp." + std::to_string(::getpid()))));
  EXPECT_TRUE(fs::exists(d / "store.json2.tmp.99999999"));
  EXPECT_TRUE(fs::exists(d / "other.json.tmp.99999999"));
  EXPECT_EQ(util::remove_stale_temp_files_of(d / "missing" / "store.json"), 0);
  fs::remove_all(d);
}

// The child: three atomic writes; run with AUXFT_FAULT_KILL_AT_RENAME=2.
TEST(AtomicFile, DISABLED_ChildWritesThree) {
  const char* dir = std::getenv("AUXFT_UTIL_CHILD_DIR");
  ASSERT_NE(dir, nullptr);
  for (int i = 1; i <= 3; ++i) util::write_file_atomic(fs::path(dir) / ("f" + std::to_string(i)), "v");
}

TEST(AtomicFile, FaultHookKillsBeforeTheNthRename) {
  const fs::path d = fresh_dir("kill");
  const std::string cmd = "AUXFT_UTIL_CHILD_DIR=" + d.string() + " AUXFT_FAULT_KILL_AT_RENAME=2 /proc/" +
                          std::to_string(::getpid()) +
                          "/exe --gtest_also_run_disabled_tests --gtest_filter=AtomicFile.DISABLED_ChildWritesThree"
                          " > /dev/null 2>&1";
  const int status = std::system(cmd.c_str());
  // system() runs sh -c: the shell either execs the child (then it is the one
  // killed) or reports the child's SIGKILL as exit status 128+9.
  const bool killed = (WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL) ||
                      (WIFEXITED(status) && WEXITSTATUS(status) == 128 + SIGKILL);
  EXPECT_TRUE(killed) << "status " << status;
  EXPECT_TRUE(fs::exists(d / "f1"));
  EXPECT_FALSE(fs::exists(d / "f2"));  // killed before this rename
  EXPECT_FALSE(fs::exists(d / "f3"));
  // The dead writer's temp file is there, and recognised as stale.
  EXPECT_EQ(count_entries(d), 2);
  EXPECT_EQ(util::remove_stale_temp_files(d), 1);
  EXPECT_EQ(count_entries(d), 1);
  fs::remove_all(d);
}
