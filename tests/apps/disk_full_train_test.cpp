// Issue 15 item 5 for `auxft train` (see disk_full_test.cpp): a disk that
// fills between epochs, a read-only run folder, its lock file on a read-only
// disk, and a disk remounted read-only while the run goes on.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <string>
#include <thread>
#include <vector>

#include "nn/checkpoint.h"
#include "nn/safetensors.h"
#include "tests/apps/cli_child.h"
#include "tests/apps/disk_full_support.h"

namespace {

namespace fs = std::filesystem;
using namespace auxft::testing::disk;  // inputs(), snapshot(), expect_refused(), SmallFs, run_cli, ...

// A 2-epoch training on a disk with room for one epoch's checkpoints but not
// for the second's temp file: the run stops naming it, epoch 1's files load,
// and after the disk grows `--resume` finishes the run.
TEST(DiskFull, TrainStopsKeepsTheLastEpochAndResumes) {
  const int64_t w = static_cast<int64_t>(fs::file_size(inputs().weights));
  // Epoch 1: last_state (~4 w: model, 2 Adam slots, EMA) + last + best (w each) + ~1 MB of plots.
  SmallFs small("auxft_disk_train", (15 * w / 2) / 1024);
  AUXFT_REQUIRE_SMALL_FS(small);
  const fs::path run = small.dir() / "run";
  const std::vector<std::string> args{"train", "--data", inputs().yaml.string(), "--no-distill", "--imgsz", "64",
                                      "--epochs", "2", "--batch", "1", "--workers", "1", "--out", run.string(),
                                      "--exist-ok"};
  const CliRun r = run_cli(args, inputs().dir);
  EXPECT_FALSE(r.signalled) << r.output;
  ASSERT_NE(r.code, 0) << r.output;
  EXPECT_NE(r.output.find(kFull + (run / "weights").string()), std::string::npos) << r.output;
  EXPECT_TRUE(temp_files_under(small.dir()).empty()) << temp_files_under(small.dir()).front();
  const auto state = auxft::nn::TrainingState::load((run / "weights" / "last_state.safetensors").string());
  EXPECT_EQ(state.meta.epoch, auxft::nn::Checkpoint::load((run / "weights" / "last.safetensors").string()).meta.epoch);
  const std::string csv = read_bytes(run / "results.csv");
  EXPECT_LE(std::count(csv.begin(), csv.end(), '\n'), 3) << csv;  // header + at most the 2 epochs

  ASSERT_TRUE(small.resize(16 * w / 1024));
  const CliRun resumed = run_cli({"train", "--resume", run.string(), "--workers", "1"}, inputs().dir);
  expect_ok(resumed);
  const std::string csv2 = read_bytes(run / "results.csv");
  EXPECT_EQ(std::count(csv2.begin(), csv2.end(), '\n'), 3) << csv2;
}

// The run folder on a read-only disk: refused naming the folder, nothing
// written (the trainer's create_directories once said "filesystem error:
// cannot create directories: Read-only file system [P]").
TEST(DiskFull, TrainIntoAReadOnlyFolder) {
  SmallFs small("auxft_disk_train_ro", 256);
  AUXFT_REQUIRE_SMALL_FS(small);
  ASSERT_TRUE(small.set_read_only(true));
  const fs::path run = small.dir() / "run";
  const CliRun r = run_cli({"train", "--data", inputs().yaml.string(), "--no-distill", "--imgsz", "64", "--epochs",
                            "1", "--batch", "1", "--workers", "1", "--out", run.string()},
                           inputs().dir);
  expect_refused(r, kReadOnly, run, small.dir(), {});
}

// util/run_lock on a read-only run folder (a resumed or --exist-ok run whose
// folder exists): its lock file is the first write, worded as every failed
// write (it read "cannot open lock file P: Read-only file system").
TEST(DiskFull, TrainOnAReadOnlyRunDirNamesTheLockFile) {
  SmallFs small("auxft_disk_train_lock", 256);
  AUXFT_REQUIRE_SMALL_FS(small);
  const fs::path run = small.dir() / "run";
  fs::create_directories(run / "weights");
  ASSERT_TRUE(small.set_read_only(true));
  const CliRun r = run_cli({"train", "--data", inputs().yaml.string(), "--no-distill", "--imgsz", "64", "--epochs",
                            "1", "--batch", "1", "--workers", "1", "--out", run.string(), "--exist-ok"},
                           inputs().dir);
  expect_refused(r, kReadOnly, run / ".auxft.lock", small.dir(), {});
}

// The disk turns read-only between epochs (remount,ro while the run goes on;
// possible because the run keeps no file open for writing, its lock included):
// the run stops at its next write naming it, results.csv holds whole rows,
// last/last_state load, and with the disk writable again --resume finishes.
TEST(DiskFull, TrainOnADiskTurnedReadOnlyMidRunStopsAndResumes) {
  SmallFs small("auxft_disk_train_ro_mid", 262144);  // room for 2 epochs of yolov8n checkpoints
  AUXFT_REQUIRE_SMALL_FS(small);
  const fs::path run = small.dir() / "run", log = inputs().dir / "train_ro_mid.log";
  constexpr int kEpochs = 10;
  const auxft::testing::CliChild c = auxft::testing::start_cli(
      {"train", "--data", inputs().yaml.string(), "--no-distill", "--imgsz", "64", "--epochs", std::to_string(kEpochs),
       "--batch", "1", "--workers", "1", "--out", run.string(), "--exist-ok"},
      log, {"OMP_NUM_THREADS=1"});
  auto csv_lines = [&] {
    const std::string csv = read_bytes(run / "results.csv");
    return std::count(csv.begin(), csv.end(), '\n');
  };
  const auto t0 = std::chrono::steady_clock::now();
  // Epoch 1 saved: its results.csv row and its last.safetensors (written after last_state).
  while ((csv_lines() < 2 || !fs::exists(run / "weights" / "last.safetensors")) &&
         std::chrono::steady_clock::now() - t0 < std::chrono::seconds(120))
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  // EBUSY while a checkpoint's temp file is open for writing: retry.
  bool ro = false;
  for (int i = 0; i < 400 && !(ro = small.set_read_only(true)); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  const int status = auxft::testing::wait_child(c);
  const std::string out = auxft::testing::read_log(log);
  ASSERT_TRUE(ro) << "could not remount read-only (" << std::strerror(errno) << ")\n" << out;
  ASSERT_TRUE(WIFEXITED(status)) << out;
  ASSERT_NE(WEXITSTATUS(status), 0) << "the run finished before the disk turned read-only:\n" << out;
  EXPECT_NE(out.find(kReadOnly + run.string()), std::string::npos) << out;
  const std::string csv = read_bytes(run / "results.csv");
  const int64_t rows = std::count(csv.begin(), csv.end(), '\n') - 1;
  ASSERT_GE(rows, 1) << csv;
  EXPECT_LT(rows, kEpochs);
  EXPECT_EQ(csv.back(), '\n') << "torn last row:\n" << csv;
  // last may lag last_state by an epoch (stopped between the two; --resume re-writes it).
  const auto state = auxft::nn::TrainingState::load((run / "weights" / "last_state.safetensors").string());
  const int64_t last_epoch = auxft::nn::Checkpoint::load((run / "weights" / "last.safetensors").string()).meta.epoch;
  EXPECT_GE(last_epoch, state.meta.epoch - 1);
  EXPECT_LE(last_epoch, state.meta.epoch);
  ASSERT_TRUE(small.set_read_only(false));
  expect_ok(run_cli({"train", "--resume", run.string(), "--workers", "1"}, inputs().dir));
  const std::string csv2 = read_bytes(run / "results.csv");
  EXPECT_EQ(std::count(csv2.begin(), csv2.end(), '\n'), kEpochs + 1) << csv2;
  EXPECT_EQ(csv2.substr(0, csv.size()), csv) << "the resumed run rewrote the rows before the stop";
  EXPECT_TRUE(temp_files_under(small.dir()).empty()) << temp_files_under(small.dir()).front();
}

}  // namespace
