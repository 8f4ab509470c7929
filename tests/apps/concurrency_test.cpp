// Issue 15 item 6 with real processes: enrolls run at once on one prototype
// store all survive (the store's flock), and a second `auxft train` into a
// run directory in use is refused, naming the holder (util/run_lock.h).
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "nn/safetensors.h"
#include "nn/yolo/yolov8.h"
#include "nn/yolo/yolov8_io.h"
#include "tests/apps/cli_child.h"
#include "tests/apps/cli_run.h"
#include "tests/support/temp_dirs.h"

namespace {

namespace fs = std::filesystem;
using namespace auxft;
using auxft::testing::run_cli;

fs::path write_model(const fs::path& dir) {
  const fs::path p = dir / "model.safetensors";
  nn::YoloV8 m({'n', 2, 4, true});
  nn::write_safetensors(p.string(), m.state_dict(), nn::yolov8_metadata(m, {"cat", "dog"}));
  return p;
}

// name -> shots, from `personalize list` ("  name  coarse-id coarse-name  shots  ...").
std::map<std::string, int> listed_shots(const fs::path& store, const fs::path& dir) {
  const auto r = run_cli({"personalize", "list", "--store", store.string()}, dir);
  EXPECT_EQ(r.code, 0) << r.output;
  std::map<std::string, int> shots;
  std::istringstream in(r.output);
  std::string line;
  std::getline(in, line);  // "<store>: N instance(s), ..."
  std::getline(in, line);  // the header
  while (std::getline(in, line)) {
    std::istringstream f(line);
    std::string name, coarse_id, coarse_name;
    int n = -1;
    f >> name >> coarse_id >> coarse_name >> n;
    shots[name] = n;
  }
  return shots;
}

}  // namespace

// 3 processes x 5 enrolls, all at once: every enroll is in the store.
TEST(Concurrency, SimultaneousEnrollsOnOneStoreLoseNothing) {
  const fs::path dir = auxft::testing::fresh_process_temp_dir("conc_enroll");
  const fs::path model = write_model(dir), store = dir / "store.json";
  const fs::path img = dir / "a.png";
  cv::Mat pic(48, 64, CV_8UC3, cv::Scalar(40, 90, 160));
  pic(cv::Rect(30, 10, 28, 30)).setTo(cv::Scalar(0, 0, 255));
  ASSERT_TRUE(cv::imwrite(img.string(), pic));
  constexpr int kProcs = 3, kEnrolls = 5;
  std::vector<pid_t> pids;
  for (int p = 0; p < kProcs; ++p) {
    const pid_t pid = ::fork();
    if (pid == 0) {
      const fs::path own = dir / ("proc" + std::to_string(p));
      fs::create_directories(own);
      int failed = 0;
      for (int k = 0; k < kEnrolls; ++k) {
        const std::string box = std::to_string(2 + k) + ",4,40,40";  // a different vector each time
        const auto r = run_cli({"personalize", "enroll", "--model", model.string(), "--store", store.string(),
                                "--features", "last", "--imgsz", "64", "--threads", "1", "--image", img.string(),
                                "--box", box, "--name", "p" + std::to_string(p), "--coarse", "cat"},
                               own);
        if (r.code != 0) ++failed;
      }
      ::_exit(failed);
    }
    pids.push_back(pid);
  }
  for (pid_t pid : pids) {
    int status = 0;
    ::waitpid(pid, &status, 0);
    EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << "an enroll failed, status " << status;
  }
  const std::map<std::string, int> shots = listed_shots(store, dir);
  EXPECT_EQ(shots, (std::map<std::string, int>{{"p0", kEnrolls}, {"p1", kEnrolls}, {"p2", kEnrolls}}));
}

namespace {

std::string tiny_dataset(const fs::path& dir) {
  fs::create_directories(dir / "images");
  fs::create_directories(dir / "labels");
  for (int i = 0; i < 4; ++i) {
    cv::Mat img(64, 64, CV_8UC3, cv::Scalar(60 + 30 * i, 110, 140));
    cv::rectangle(img, {10 + 6 * i, 12}, {34 + 6 * i, 36}, cv::Scalar(20, 20, 230), -1);
    cv::imwrite((dir / "images" / ("im" + std::to_string(i) + ".png")).string(), img);
    std::ofstream(dir / "labels" / ("im" + std::to_string(i) + ".txt")) << "0 " << (22 + 6 * i) / 64.0 << " 0.375 0.375 0.375\n";
  }
  std::ofstream(dir / "data.yaml") << "path: " << dir.string() << "\ntrain: images\nval: images\nnames:\n  0: box\n";
  return (dir / "data.yaml").string();
}

std::vector<std::string> train_args(const std::string& yaml, const fs::path& run, int epochs) {
  return {"train", "--data", yaml, "--out", run.string(), "--exist-ok", "--no-distill", "--imgsz", "64",
          "--batch", "2", "--epochs", std::to_string(epochs), "--workers", "1", "--warmup-iters", "0"};
}

std::string slurp(const fs::path& p) {
  std::ifstream in(p);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

}  // namespace

TEST(Concurrency, SecondTrainIntoARunDirInUseIsRefusedNamingThePid) {
  const fs::path dir = auxft::testing::fresh_process_temp_dir("conc_train");
  const std::string yaml = tiny_dataset(dir / "data");
  const fs::path run = dir / "run", lock = run / ".auxft.lock";
  const std::vector<std::string> env = {"OMP_NUM_THREADS=1"};
  auxft::testing::CliChild first = auxft::testing::start_cli(train_args(yaml, run, 200), dir / "first.log", env);
  // Wait until the first run holds the lock (its pid is in the file).
  const std::string pid_line = std::to_string(first.pid) + "\n";
  for (int i = 0; i < 600 && slurp(lock) != pid_line; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  ASSERT_EQ(slurp(lock), pid_line) << auxft::testing::read_log(first.log);
  for (int i = 0; i < 600 && !fs::exists(run / "args.yaml"); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  const std::string args_before = slurp(run / "args.yaml");

  const auto second = run_cli(train_args(yaml, run, 1), dir);
  EXPECT_EQ(second.code, 1) << second.output;
  EXPECT_NE(second.output.find("run dir " + run.string() + " is in use by pid " + std::to_string(first.pid) +
                               " (lock file " + lock.string() + ")"),
            std::string::npos)
      << second.output;
  EXPECT_EQ(slurp(run / "args.yaml"), args_before) << "the refused run wrote into the run dir";
  EXPECT_EQ(::waitpid(first.pid, nullptr, WNOHANG), 0) << "the first run did not keep running";

  // Killed, the first run leaves its lock file; it must not block a new run.
  ::kill(first.pid, SIGKILL);
  auxft::testing::wait_child(first);
  ASSERT_EQ(slurp(lock), pid_line);
  const auto after = run_cli(train_args(yaml, run, 1), dir);
  EXPECT_EQ(after.code, 0) << after.output;
}
