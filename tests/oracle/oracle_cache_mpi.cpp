// `mpirun -np N auxft cache-oracle` (label: mpi): the built CLI launched by
// mpirun as a child process on the oracle cache fixture's dataset (12 images,
// one of them undecodable; shards of 3, so ranks 0 and 1 own two each). The
// folder an N-rank job writes must equal, byte for byte, the one a single
// process writes; a job killed mid-way resumes with the other N to the same
// bytes; ranks that see different datasets stop before anything is written.
// Skipped only when this build has no MPI or mpirun is not installed.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "dist/process_group.h"
#include "tests/oracle/oracle_cache_fixture.h"
#include "tests/support/temp_dirs.h"

namespace auxft::oracle::testing {
namespace {

struct ChildRun {
  int code = -1;  // exit status; -1 when killed by a signal
  std::string output;
};

// Runs argv (argv[0] looked up on PATH) with extra environment, output captured.
ChildRun run(const std::vector<std::string>& args, const fs::path& log, const std::vector<std::string>& env = {}) {
  std::vector<std::string> a = args;
  std::vector<char*> argv;
  for (auto& s : a) argv.push_back(s.data());
  argv.push_back(nullptr);
  const pid_t pid = ::fork();
  if (pid == 0) {
    for (const auto& e : env) ::putenv(const_cast<char*>(e.c_str()));
    const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    ::dup2(fd, 1), ::dup2(fd, 2);
    ::execvp(argv[0], argv.data());
    ::_exit(127);
  }
  int status = 0;
  ::waitpid(pid, &status, 0);
  ChildRun r;
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  std::ifstream in(log);
  r.output.assign(std::istreambuf_iterator<char>(in), {});
  return r;
}

bool have_mpirun() { return std::system("command -v mpirun > /dev/null 2>&1") == 0; }

#define SKIP_WITHOUT_MPI()                                                           \
  if (!dist::built_with_mpi()) GTEST_SKIP() << "this build has no MPI (AUXFT_MPI)"; \
  if (!have_mpirun()) GTEST_SKIP() << "mpirun is not installed"

const std::vector<std::string> kMpirun = {"mpirun", "--allow-run-as-root", "--oversubscribe"};

std::vector<std::string> cache_args(const fs::path& yaml, const fs::path& out) {
  return {AUXFT_CLI_EXE, "cache-oracle", "--oracle", "builtin", "--data", yaml.string(), "--imgsz",
          std::to_string(kImgsz), "--shard-size", "3", "--out", out.string(), "--threads", "1"};
}

// `mpirun -np n` of the same command on every rank.
std::vector<std::string> mpirun(int n, const std::vector<std::string>& cmd) {
  std::vector<std::string> a = kMpirun;
  a.insert(a.end(), {"-np", std::to_string(n)});
  a.insert(a.end(), cmd.begin(), cmd.end());
  return a;
}

// Two ranks with a command each (MPMD: `mpirun -np 1 A : -np 1 B`).
std::vector<std::string> mpirun_pair(const std::vector<std::string>& rank0, const std::vector<std::string>& rank1) {
  std::vector<std::string> a = kMpirun;
  a.insert(a.end(), {"-np", "1"});
  a.insert(a.end(), rank0.begin(), rank0.end());
  a.insert(a.end(), {":", "-np", "1"});
  a.insert(a.end(), rank1.begin(), rank1.end());
  return a;
}

// The fixture's dataset plus images/val/v_bad.png, which does not decode: it
// sorts last (index 11), into shard 3, which rank 1 owns in a 2-rank job.
struct MpiFixture {
  fs::path dir, yaml, reference;
  explicit MpiFixture(const std::string& name) {
    dir = fresh_dir("cache_mpi_" + name);
    auxft::testing::remove_at_exit(dir);
    yaml = make_dataset(dir / "ds");
    write_text(dir / "ds/images/val/v_bad.png", "not a png");
    reference = dir / "one_process";
    const ChildRun r = run(cache_args(yaml, reference), dir / "log_reference.txt");
    EXPECT_EQ(r.code, 0) << r.output;
  }
};

TEST(OracleCacheMpi, TwoRanksWriteTheBytesOneProcessWrites) {
  SKIP_WITHOUT_MPI();
  MpiFixture f("same");
  const fs::path two = f.dir / "two_ranks";
  const ChildRun r = run(mpirun(2, cache_args(f.yaml, two)), f.dir / "log_two.txt");
  ASSERT_EQ(r.code, 0) << r.output;
  expect_identical_dirs(f.reference, two);
  // The undecodable image is rank 1's: its warning comes from rank 1, and its
  // reason reaches the manifest rank 0 writes.
  EXPECT_NE(r.output.find("rank 1: warning: " + (f.dir / "ds/images/val/v_bad.png").string()), std::string::npos)
      << r.output;
  const std::string manifest = read_text(two / "manifest.json");
  EXPECT_NE(manifest.find("\"error\""), std::string::npos) << manifest;
  EXPECT_NE(r.output.find("12 images in 4 shards: 12 computed, 0 kept from an earlier run, 1 failed; 4 shards written"),
            std::string::npos)
      << r.output;
  // A rerun with 2 ranks keeps everything and changes nothing.
  const ChildRun again = run(mpirun(2, cache_args(f.yaml, two)), f.dir / "log_again.txt");
  ASSERT_EQ(again.code, 0) << again.output;
  EXPECT_NE(again.output.find("0 computed, 12 kept from an earlier run, 1 failed; 0 shards written, 4 kept"),
            std::string::npos)
      << again.output;
  expect_identical_dirs(f.reference, two);
}

TEST(OracleCacheMpi, JobKilledOnRankOneResumesWithOneProcess) {
  SKIP_WITHOUT_MPI();
  MpiFixture f("kill2");
  const fs::path out = f.dir / "cut";
  // Rank 1 SIGKILLs itself at its second shard rename (shard 3; shard 1 is in
  // place); mpirun then ends rank 0 wherever it is.
  const std::vector<std::string> args = cache_args(f.yaml, out);
  std::vector<std::string> killed = {"env", "AUXFT_FAULT_KILL_AT_RENAME=2"};
  killed.insert(killed.end(), args.begin(), args.end());
  const ChildRun cut = run(mpirun_pair(args, killed), f.dir / "log_cut.txt");
  ASSERT_NE(cut.code, 0) << cut.output;
  EXPECT_TRUE(fs::exists(out / "shard-00001.bin"));
  EXPECT_FALSE(fs::exists(out / "shard-00003.bin"));
  const ChildRun resumed = run(args, f.dir / "log_resumed.txt");
  ASSERT_EQ(resumed.code, 0) << resumed.output;
  EXPECT_NE(resumed.output.find("kept from an earlier run"), std::string::npos) << resumed.output;
  expect_identical_dirs(f.reference, out);
}

TEST(OracleCacheMpi, OneProcessKilledMidWayResumesWithTwoRanks) {
  SKIP_WITHOUT_MPI();
  MpiFixture f("kill1");
  const fs::path out = f.dir / "cut";
  // Renames of one process: the first manifest, shard 0, its manifest, then
  // shard 1: killed there, shard 0 alone is in place.
  const ChildRun cut = run(cache_args(f.yaml, out), f.dir / "log_cut.txt", {"AUXFT_FAULT_KILL_AT_RENAME=4"});
  ASSERT_EQ(cut.code, -1) << cut.output;
  EXPECT_TRUE(fs::exists(out / "shard-00000.bin"));
  EXPECT_FALSE(fs::exists(out / "shard-00001.bin"));
  const ChildRun resumed = run(mpirun(2, cache_args(f.yaml, out)), f.dir / "log_resumed.txt");
  ASSERT_EQ(resumed.code, 0) << resumed.output;
  EXPECT_NE(resumed.output.find("9 computed, 3 kept from an earlier run, 1 failed; 3 shards written, 1 kept"),
            std::string::npos)
      << resumed.output;
  expect_identical_dirs(f.reference, out);
}

TEST(OracleCacheMpi, RankSeeingAnotherDatasetStopsTheJobBeforeAnythingIsWritten) {
  SKIP_WITHOUT_MPI();
  MpiFixture f("differ");
  // Rank 1's copy of the dataset lacks images/train/t3.png.
  fs::copy(f.dir / "ds", f.dir / "ds_copy", fs::copy_options::recursive);
  for (const auto& e : fs::recursive_directory_iterator(f.dir / "ds"))  // same stamps: only t3 differs
    fs::last_write_time(f.dir / "ds_copy" / fs::relative(e.path(), f.dir / "ds"), fs::last_write_time(e.path()));
  fs::remove(f.dir / "ds_copy/images/train/t3.png");
  const fs::path out = f.dir / "out";
  const ChildRun r = run(mpirun_pair(cache_args(f.yaml, out), cache_args(f.dir / "ds_copy/data.yaml", out)),
                    f.dir / "log_differ.txt");
  EXPECT_NE(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("rank 1 sees another cache job than rank 0"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("first image that differs, line"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("rank 0 has 'image images/train/t3.png size"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("rank 1 has 'image images/train/t4.png size"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(out)) << "nothing may be written";
}

}  // namespace
}  // namespace auxft::oracle::testing
