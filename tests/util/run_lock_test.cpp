// util/run_lock: one process at a time in an output folder. The holder is a
// real second process (fork), so the flock semantics tested are the ones two
// `auxft` commands meet; killing it shows a stale lock file never blocks.
#include "util/run_lock.h"

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>

#include "tests/support/temp_dirs.h"

namespace fs = std::filesystem;
using auxft::util::RunLock;

namespace {

std::string lock_error(const fs::path& dir) {
  try {
    RunLock l = RunLock::acquire(dir, "run dir");
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "";
}

std::string slurp(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// A child process that takes the lock, says so through a pipe, then sleeps
// until killed. Returns its pid.
pid_t child_holding_lock(const fs::path& dir) {
  int fds[2];
  if (::pipe(fds) != 0) throw std::runtime_error("pipe");
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::close(fds[0]);
    try {
      RunLock l = RunLock::acquire(dir, "run dir");
      (void)!::write(fds[1], "L", 1);
      for (;;) ::pause();
    } catch (...) {
      ::_exit(3);
    }
  }
  ::close(fds[1]);
  char c = 0;
  const ssize_t n = ::read(fds[0], &c, 1);
  ::close(fds[0]);
  if (n != 1) throw std::runtime_error("the child did not take the lock");
  return pid;
}

}  // namespace

TEST(RunLock, SecondHolderIsRefusedNamingDirPidAndLockFile) {
  const fs::path dir = auxft::testing::fresh_process_temp_dir("run_lock_refuse");
  RunLock held = RunLock::acquire(dir, "run dir");
  EXPECT_EQ(held.file(), dir / ".auxft.lock");
  EXPECT_EQ(slurp(dir / ".auxft.lock"), std::to_string(::getpid()) + "\n");
  // A second open file of the same process conflicts as another process would.
  EXPECT_EQ(lock_error(dir), "run dir " + dir.string() + " is in use by pid " + std::to_string(::getpid()) +
                                 " (lock file " + (dir / ".auxft.lock").string() + ")");
}

TEST(RunLock, ReleasedWhenDestroyedOrMoved) {
  const fs::path dir = auxft::testing::fresh_process_temp_dir("run_lock_release");
  { RunLock l = RunLock::acquire(dir, "run dir"); }
  RunLock a = RunLock::acquire(dir, "run dir");
  RunLock b = std::move(a);  // still held, by b
  EXPECT_NE(lock_error(dir), "");
  fs::create_directories(dir / "other");
  b = RunLock::acquire(dir / "other", "x");  // b now holds another folder's lock: this one is free
  EXPECT_EQ(lock_error(dir), "");
  EXPECT_NE(lock_error(dir / "other"), "");
}

TEST(RunLock, AnotherProcessBlocksUntilKilledAndItsStaleFileDoesNot) {
  const fs::path dir = auxft::testing::fresh_process_temp_dir("run_lock_process");
  const pid_t holder = child_holding_lock(dir);
  EXPECT_EQ(lock_error(dir), "run dir " + dir.string() + " is in use by pid " + std::to_string(holder) +
                                 " (lock file " + (dir / ".auxft.lock").string() + ")");
  ::kill(holder, SIGKILL);
  int status = 0;
  ::waitpid(holder, &status, 0);
  ASSERT_TRUE(WIFSIGNALED(status));
  // The dead holder's file is still there, with its pid: it must not block.
  EXPECT_EQ(slurp(dir / ".auxft.lock"), std::to_string(holder) + "\n");
  RunLock mine = RunLock::acquire(dir, "run dir");
  EXPECT_EQ(slurp(dir / ".auxft.lock"), std::to_string(::getpid()) + "\n");
}

TEST(RunLock, MissingFolderNamesTheLockFile) {
  const fs::path dir = auxft::testing::fresh_process_temp_dir("run_lock_missing") / "nope";
  const std::string msg = lock_error(dir);
  // Worded as every failed write (util/write_error.h): the reason, then the lock file.
  EXPECT_EQ(msg, "no such file or directory writing " + (dir / ".auxft.lock").string()) << msg;
}
