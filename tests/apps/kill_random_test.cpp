// Issue 15 item 4: `auxft train` really killed (SIGKILL from outside) at
// random instants, N times in a row, resumed each time. After every kill the
// run's files must be usable: last/best load with the checkpoint reader,
// results.csv has one whole row per epoch, epochs strictly increasing; at the
// end no temp file is left and the weights equal an uninterrupted run's bit
// for bit. The delays come from a seed printed with every failure (set
// AUXFT_KILL_SEED to replay one); each kill prints what the run was doing.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "core/tensor.h"
#include "nn/checkpoint.h"
#include "nn/safetensors.h"
#include "tests/apps/cli_child.h"
#include "tests/support/checkpoint_compare.h"
#include "tests/support/temp_dirs.h"

namespace {

namespace fs = std::filesystem;
using namespace auxft;
using auxft::testing::CliChild;
using auxft::testing::expect_same_tensors;

// Six 64x64 images, one filled square or circle each; train = val.
std::string tiny_dataset(const fs::path& dir) {
  fs::create_directories(dir / "images");
  fs::create_directories(dir / "labels");
  for (int i = 0; i < 6; ++i) {
    cv::Mat img(64, 64, CV_8UC3, cv::Scalar(60 + 20 * i, 110, 140));
    const int cls = i % 2, x = 8 + 5 * i, y = 30 - 3 * i, s = 20;
    if (cls == 0) cv::rectangle(img, {x, y}, {x + s, y + s}, cv::Scalar(20, 20, 230), -1);
    else cv::circle(img, {x + s / 2, y + s / 2}, s / 2, cv::Scalar(230, 40, 30), -1);
    cv::imwrite((dir / "images" / ("im" + std::to_string(i) + ".png")).string(), img);
    std::ofstream(dir / "labels" / ("im" + std::to_string(i) + ".txt"))
        << cls << " " << (x + s / 2.0) / 64 << " " << (y + s / 2.0) / 64 << " " << s / 64.0 << " " << s / 64.0 << "\n";
  }
  std::ofstream(dir / "data.yaml") << "path: " << dir.string() << "\ntrain: images\nval: images\nnames:\n  0: box\n  1: disc\n";
  return (dir / "data.yaml").string();
}

constexpr int kEpochs = 4;

std::vector<std::string> fresh_args(const std::string& yaml, const fs::path& run) {
  return {"train", "--data", yaml, "--out", run.string(), "--exist-ok", "--no-distill", "--imgsz", "64",
          "--batch", "2", "--epochs", std::to_string(kEpochs), "--workers", "1", "--warmup-iters", "0",
          "--seed", "5"};
}

const std::vector<std::string> kEnv = {"OMP_NUM_THREADS=1"};

fs::path weights(const fs::path& run, const char* name) { return run / "weights" / name; }

std::vector<std::string> split(const std::string& s, char sep) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  for (std::string f; std::getline(ss, f, sep);) out.push_back(f);
  return out;
}

// results.csv: a header and one row per finished epoch, 1, 2, ... in order,
// every row as wide as the header. Returns the number of rows.
int check_results_csv(const fs::path& run) {
  std::ifstream in(run / "results.csv");
  if (!in) return 0;
  std::string header;
  std::getline(in, header);
  const size_t width = split(header, ',').size();
  EXPECT_GT(width, 3u) << header;
  int rows = 0;
  for (std::string line; std::getline(in, line);) {
    const std::vector<std::string> f = split(line, ',');
    EXPECT_EQ(f.size(), width) << "torn row: " << line;
    if (f.empty()) continue;
    EXPECT_EQ(std::stod(f[0]), rows + 1) << "epochs not 1, 2, ... in order: " << line;
    ++rows;
  }
  return rows;
}

void check_checkpoints_load(const fs::path& run) {
  for (const char* name : {"last.safetensors", "best.safetensors"}) {
    if (fs::exists(weights(run, name))) {
      EXPECT_NO_THROW(nn::Checkpoint::load(weights(run, name).string())) << name;
    }
  }
  if (fs::exists(weights(run, "last_state.safetensors"))) {
    EXPECT_NO_THROW(nn::read_safetensors(weights(run, "last_state.safetensors").string())) << "last_state";
  }
}

std::vector<std::string> temp_files(const fs::path& run) {
  std::vector<std::string> found;
  for (const fs::path& d : {run, run / "weights"})
    if (fs::is_directory(d))
      for (const auto& e : fs::directory_iterator(d))
        if (e.path().filename().string().find(".tmp.") != std::string::npos) found.push_back(e.path().string());
  return found;
}

// The last line the child printed (progress bars end lines with '\r').
std::string last_line(const fs::path& log) {
  std::string s = auxft::testing::read_log(log);
  for (char& c : s)
    if (c == '\r') c = '\n';
  std::vector<std::string> lines = split(s, '\n');
  while (!lines.empty() && lines.back().find_first_not_of(' ') == std::string::npos) lines.pop_back();
  return lines.empty() ? "(nothing yet)" : lines.back().substr(0, 90);
}

double ms_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

// True while the child runs (it is not reaped).
bool running(const CliChild& c) {
  siginfo_t info{};
  return ::waitid(P_PID, static_cast<id_t>(c.pid), &info, WEXITED | WNOHANG | WNOWAIT) == 0 && info.si_pid == 0;
}

// Waits until the child has logged its "train: ... logging to" line (its
// start-up is over) or has exited; returns the milliseconds waited.
double wait_for_startup(const CliChild& c) {
  const auto t0 = std::chrono::steady_clock::now();
  while (running(c) && auxft::testing::read_log(c.log).find("logging to") == std::string::npos)
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  return ms_since(t0);
}

bool killed(int status) { return WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL; }

// The next start: resume once a checkpoint exists, else a fresh start.
std::vector<std::string> next_args(const std::string& yaml, const fs::path& run) {
  if (fs::exists(weights(run, "last_state.safetensors"))) return {"train", "--resume", run.string()};
  return fresh_args(yaml, run);
}

}  // namespace

TEST(KillRandom, TrainKilledAtRandomInstantsResumesToTheUninterruptedWeights) {
  const fs::path dir = auxft::testing::fresh_process_temp_dir("kill_random_train");
  const std::string yaml = tiny_dataset(dir / "data");
  // The uninterrupted run, timed: the kills fall inside its duration.
  // Its start-up (until it logs "train: ...") is timed apart: a kill then
  // falls after a start-up, inside the training that is left.
  const fs::path straight = dir / "straight";
  const auto t0 = std::chrono::steady_clock::now();
  CliChild c = auxft::testing::start_cli(fresh_args(yaml, straight), dir / "straight.log", kEnv);
  const double startup_ms = wait_for_startup(c);
  ASSERT_EQ(auxft::testing::wait_child(c), 0) << auxft::testing::read_log(c.log);
  const double run_ms = ms_since(t0);
  ASSERT_LT(startup_ms, run_ms) << "no \"logging to\" line: " << auxft::testing::read_log(c.log);

  const char* seed_env = std::getenv("AUXFT_KILL_SEED");
  const unsigned seed = seed_env ? static_cast<unsigned>(std::strtoul(seed_env, nullptr, 10)) : std::random_device{}();
  SCOPED_TRACE("AUXFT_KILL_SEED=" + std::to_string(seed) + " (uninterrupted run " + std::to_string(run_ms) +
               " ms, start-up " + std::to_string(startup_ms) + " ms)");
  std::mt19937 rng(seed);
  // One kill in five during the start-up (dataset scan, checkpoint load);
  // the others after the child's start-up (seen in its log: the start-up
  // time swings with the load) plus 0 to 0.9 of the training left (by epochs
  // saved): in steps, validation and checkpoint writes, seldom after the end.
  // Each epoch's checkpoint survives the next kill, so the chain moves on.
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const double train_ms = std::max(run_ms - startup_ms, 1.0);
  const fs::path run = dir / "killed";
  int kills = 0;
  bool finished = false;
  for (int k = 0; k < 8 && !finished; ++k) {
    const int left = kEpochs - check_results_csv(run);
    const double draw = u(rng);
    const bool in_startup = draw < 0.2;
    c = auxft::testing::start_cli(next_args(yaml, run), dir / "killed.log", kEnv);
    const auto started = std::chrono::steady_clock::now();
    if (in_startup) {
      std::this_thread::sleep_for(std::chrono::duration<double, std::milli>(draw / 0.2 * startup_ms));
    } else {
      wait_for_startup(c);
      std::this_thread::sleep_for(std::chrono::duration<double, std::milli>((draw - 0.2) / 0.8 * 0.9 * train_ms * left / kEpochs));
    }
    const int ms = static_cast<int>(ms_since(started));
    const std::string doing = last_line(c.log);
    ::kill(c.pid, SIGKILL);
    const int status = auxft::testing::wait_child(c);
    if (!killed(status)) {  // it finished (or failed) before the kill
      ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << auxft::testing::read_log(c.log);
      finished = true;
      break;
    }
    ++kills;
    std::printf("kill %d after %d ms, epochs saved %d, while: %s\n", kills, ms, check_results_csv(run), doing.c_str());
    check_checkpoints_load(run);
    if (::testing::Test::HasFailure()) return;
  }
  if (!finished) {
    c = auxft::testing::start_cli(next_args(yaml, run), dir / "killed.log", kEnv);
    const int status = auxft::testing::wait_child(c);
    const std::string out = auxft::testing::read_log(c.log);
    // Killed after its last file was written: the resume says it is done.
    const bool done_before = out.find("is finished, nothing to resume") != std::string::npos;
    ASSERT_TRUE((WIFEXITED(status) && WEXITSTATUS(status) == 0) || done_before) << out;
  }
  EXPECT_GE(kills, 4) << "the delays were too long to kill the run often";
  EXPECT_EQ(check_results_csv(run), kEpochs);
  check_checkpoints_load(run);
  EXPECT_EQ(temp_files(run), std::vector<std::string>{});
  for (const char* name : {"last.safetensors", "last_state.safetensors", "best.safetensors"})
    expect_same_tensors(weights(straight, name), weights(run, name));
}
