// `mpirun -np 2 auxft train` (issue 13) against one process: the same
// trajectory up to float32 reduction order, resumes across world sizes,
// bit-identical resume after a kill, and clear errors for bad launches.
// Skipped when this build has no MPI or mpirun is not installed.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <sys/wait.h>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>

#include "dist/process_group.h"
#include "nn/safetensors.h"
#include "tests/support/temp_dirs.h"

namespace {

namespace fs = std::filesystem;

fs::path test_dir() { return auxft::testing::process_temp_dir("auxft_ddp_cli"); }

bool mpi_usable() {
  return auxft::dist::built_with_mpi() && std::system("command -v mpirun > /dev/null 2>&1") == 0;
}

#define SKIP_WITHOUT_MPI() \
  if (!mpi_usable()) GTEST_SKIP() << "this build has no MPI or mpirun is missing (scripts/setup.sh installs it)"

// Eight 64x64 images, one box each, classes 0 and 1, under `dir`.
std::string write_dataset(const fs::path& dir) {
  fs::create_directories(dir / "images");
  fs::create_directories(dir / "labels");
  for (int i = 0; i < 8; ++i) {
    cv::Mat img(64, 64, CV_8UC3, cv::Scalar(90 + 10 * i, 100, 110));
    const int x = 6 + 3 * i, s = 18 + 2 * (i % 4);
    cv::rectangle(img, cv::Point(x, 10 + i), cv::Point(x + s, 10 + i + s), cv::Scalar(220 - 20 * i, 40 + 15 * i, 200), -1);
    cv::imwrite((dir / "images" / ("im" + std::to_string(i) + ".png")).string(), img);
    std::ofstream(dir / "labels" / ("im" + std::to_string(i) + ".txt"))
        << i % 2 << " " << (x + s / 2.0) / 64 << " " << (10 + i + s / 2.0) / 64 << " " << s / 64.0 << " " << s / 64.0 << "\n";
  }
  std::ofstream(dir / "data.yaml") << "path: " << dir.string() << "\ntrain: images\nval: images\nnames:\n  0: a\n  1: b\n";
  return (dir / "data.yaml").string();
}

const std::string& data_yaml() {
  static const std::string path = write_dataset(test_dir() / "data");
  return path;
}

struct Launch {
  int code = -1;
  std::string output;
};

// `auxft <args>` with `ranks` ranks (0: no mpirun), one thread each; env: extra VAR=value for every rank.
Launch launch(int ranks, const std::string& args, const std::string& env = "") {
  static int n = 0;
  const fs::path log = test_dir() / ("log" + std::to_string(++n) + ".txt");
  std::string cmd = "OMP_NUM_THREADS=1 " + env + " ";
  if (ranks > 0)
    cmd += "mpirun --allow-run-as-root --oversubscribe -np " + std::to_string(ranks) + " -x OMP_NUM_THREADS" +
           (env.empty() ? "" : " -x " + env.substr(0, env.find('='))) + " ";
  cmd += std::string(AUXFT_CLI_EXE) + " " + args + " > " + log.string() + " 2>&1";
  const int status = std::system(cmd.c_str());
  Launch r;
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  std::ifstream in(log);
  r.output.assign(std::istreambuf_iterator<char>(in), {});
  return r;
}

// A short run: 3 epochs of 2 steps at global batch 4, BN in eval mode (per-rank
// batch statistics would differ from the global batch's), SGD (Adam's first
// steps amplify a rounding difference of a near-zero gradient up to lr).
std::string train_args(const fs::path& out) {
  return "train --data " + data_yaml() + " --imgsz 64 --batch 4 --epochs 3 --workers 1 --no-distill --bn-eval "
         "--optimizer sgd --lr 0.02 --warmup-iters 0 --exist-ok --out " + out.string();
}

std::map<std::string, auxft::Tensor> state_of(const fs::path& run) {
  std::map<std::string, auxft::Tensor> m;
  for (auto& [k, t] : auxft::nn::read_safetensors((run / "weights" / "last_state.safetensors").string()).tensors)
    m[k] = t;
  return m;
}

// The largest |a - b| over the model's float tensors; -1 when the names differ.
double max_model_difference(const fs::path& a, const fs::path& b) {
  auto ta = state_of(a), tb = state_of(b);
  double worst = 0;
  for (auto& [k, t] : ta) {
    if (k.rfind("model/", 0) != 0 || t.dtype() != auxft::DType::f32) continue;
    if (!tb.count(k)) return -1;
    const float *x = t.data<float>(), *y = tb[k].data<float>();
    for (int64_t i = 0; i < t.numel(); ++i) worst = std::max(worst, static_cast<double>(std::fabs(x[i] - y[i])));
  }
  return worst;
}

bool bit_identical(const fs::path& a, const fs::path& b) {
  auto ta = state_of(a), tb = state_of(b);
  if (ta.size() != tb.size()) return false;
  for (auto& [k, t] : ta) {
    if (!tb.count(k) || tb[k].numel() != t.numel() || tb[k].dtype() != t.dtype()) return false;
    if (std::memcmp(t.raw_data(), tb[k].raw_data(), static_cast<size_t>(t.numel()) * auxft::dtype_size(t.dtype())))
      return false;
  }
  return true;
}

// 6 steps of SGD (Nesterov momentum) from the same weights, each step's
// gradient summed in another order (per rank, then over the ranks): one step
// differs by ~1 float32 ulp, and the differences grow through the following
// steps; measured max |difference| 3.5e-6 (weights |w| <= 15). 1e-5: about
// 3x that. A rank with another seed is off by 3.8e-4, skipping the
// all-reduce by 2.8e-3 (both measured by breaking the code).
constexpr double kTolerance = 1e-5;

const fs::path& uninterrupted(int ranks) {
  static std::map<int, fs::path> done;
  if (!done.count(ranks)) {
    const fs::path out = test_dir() / ("uninterrupted_np" + std::to_string(ranks));
    const Launch r = launch(ranks, train_args(out));
    EXPECT_EQ(r.code, 0) << r.output;
    done[ranks] = out;
  }
  return done[ranks];
}

// A run killed after its first epoch: SIGKILL at the 10th atomic rename (args.yaml,
// labels.jpg, train_batch0.jpg, train_batch1.jpg, results.csv, results.png,
// last_state, last, best of epoch 1; then epoch 2's results.csv).
fs::path killed_after_epoch_1(int ranks, const std::string& name) {
  const fs::path out = test_dir() / name;
  const Launch r = launch(ranks, train_args(out), "AUXFT_FAULT_KILL_AT_RENAME=10");
  EXPECT_NE(r.code, 0) << r.output;
  EXPECT_TRUE(fs::exists(out / "weights" / "last_state.safetensors")) << r.output;
  return out;
}

TEST(DataParallelTrain, TwoRanksTrainAsOneProcess) {
  SKIP_WITHOUT_MPI();
  const fs::path &one = uninterrupted(0), &two = uninterrupted(2);
  const double diff = max_model_difference(one, two);
  std::fprintf(stderr, "max |w(np 2) - w(1 process)| = %.3g\n", diff);
  EXPECT_GE(diff, 0);
  EXPECT_LE(diff, kTolerance);
  // Rank 0 alone writes: one results.csv of 3 epochs, the run's own files.
  std::ifstream csv(two / "results.csv");
  const std::string text((std::istreambuf_iterator<char>(csv)), {});
  EXPECT_EQ(std::count(text.begin(), text.end(), '\n'), 4) << text;
}

// The distillation path: the Translator learns from the built-in teacher,
// computed online by each rank on its own images; the distillation loss is
// normalised by the image count over all ranks. One epoch of 2 steps at the
// built-in oracle's smallest usable size (224: whole 14-pixel patches).
// Measured max |difference| 1.9e-9 (detector and Translator); halving rank 1's
// distillation gradient gives 3.9e-4 (checked by breaking the code).
TEST(DataParallelTrain, TwoRanksDistillAsOneProcess) {
  SKIP_WITHOUT_MPI();
  const std::string args = "train --data " + data_yaml() + " --imgsz 224 --batch 4 --epochs 1 --workers 1 --bn-eval "
                           "--optimizer sgd --lr 0.02 --warmup-iters 0 --oracle builtin --exist-ok --out ";
  const fs::path one = test_dir() / "distill_np1", two = test_dir() / "distill_np2";
  const Launch r1 = launch(0, args + one.string());
  ASSERT_EQ(r1.code, 0) << r1.output;
  const Launch r2 = launch(2, args + two.string());
  ASSERT_EQ(r2.code, 0) << r2.output;
  EXPECT_NE(r2.output.find("distill"), std::string::npos) << r2.output;  // the loss is logged
  const auto state = state_of(two);
  EXPECT_TRUE(std::any_of(state.begin(), state.end(), [](const auto& kv) { return kv.first.rfind("model/fmap", 0) == 0; }))
      << "no Translator weights in the checkpoint";
  const double diff = max_model_difference(one, two);
  std::fprintf(stderr, "distillation: max |w(np 2) - w(1 process)| = %.3g\n", diff);
  EXPECT_GE(diff, 0);
  EXPECT_LE(diff, kTolerance);
}

TEST(DataParallelTrain, TwoRanksResumeAOneProcessCheckpoint) {
  SKIP_WITHOUT_MPI();
  const fs::path run = killed_after_epoch_1(0, "killed_np1_resumed_np2");
  const Launch r = launch(2, "train --resume --workers 1 --out " + run.string());
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("resuming"), std::string::npos) << r.output;
  const double diff = max_model_difference(uninterrupted(0), run);
  EXPECT_GE(diff, 0);
  EXPECT_LE(diff, kTolerance);
}

TEST(DataParallelTrain, KilledRunsResumeBitIdenticallyWithTheSameWorldSize) {
  SKIP_WITHOUT_MPI();
  for (int ranks : {0, 2}) {
    const fs::path run = killed_after_epoch_1(ranks, "killed_np" + std::to_string(ranks));
    const Launch r = launch(ranks, "train --resume --workers 1 --out " + run.string());
    ASSERT_EQ(r.code, 0) << r.output;
    EXPECT_TRUE(bit_identical(uninterrupted(ranks), run)) << "ranks " << ranks;
  }
}

TEST(DataParallelTrain, BadLaunchesSayWhatIsWrong) {
  SKIP_WITHOUT_MPI();
  const fs::path out = test_dir() / "bad";
  Launch r = launch(2, "train --data " + data_yaml() + " --imgsz 64 --batch 1 --epochs 1 --no-distill --out " + out.string());
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find("--batch 1 (the global batch) is smaller than the 2 ranks"), std::string::npos) << r.output;
  r = launch(2, "train --data " + data_yaml() + " --imgsz 64 --batch 3 --epochs 1 --no-distill --out " + out.string());
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find("--batch 3 (the global batch) does not split evenly over 2 ranks"), std::string::npos)
      << r.output;
}

// Two ranks given the same command line in different folders: "--data data.yaml"
// names a different dataset on each (mpirun's MPMD form with -wdir).
TEST(DataParallelTrain, RanksSeeingDifferentDatasetsAreRefused) {
  SKIP_WITHOUT_MPI();
  const fs::path a = test_dir() / "site_a", b = test_dir() / "site_b";
  write_dataset(a);
  write_dataset(b);
  std::ofstream(b / "data.yaml", std::ios::app) << "# another copy\n";
  const std::string args = " " + std::string(AUXFT_CLI_EXE) + " train --data data.yaml --imgsz 64 --batch 2 --epochs 1 "
                           "--no-distill --workers 1 --exist-ok --out " + (test_dir() / "mixed").string();
  const fs::path log = test_dir() / "mixed.txt";
  const std::string cmd = "OMP_NUM_THREADS=1 mpirun --allow-run-as-root --oversubscribe -np 1 -wdir " + a.string() +
                          args + " : -np 1 -wdir " + b.string() + args + " > " + log.string() + " 2>&1";
  EXPECT_NE(std::system(cmd.c_str()), 0);
  std::ifstream in(log);
  const std::string text((std::istreambuf_iterator<char>(in)), {});
  EXPECT_NE(text.find("rank 1 runs a different data.yaml (sha256 "), std::string::npos) << text;
  EXPECT_NE(text.find("every rank must see the same dataset"), std::string::npos) << text;
}

// Every rank reads the oracle cache itself: when one rank's copy lacks a
// shard (here a per-site cache through mpirun's -wdir; on a cluster, a node
// whose filesystem view is stale), that rank's error names the file and ends
// the whole job, instead of leaving the other rank waiting in a collective.
TEST(DataParallelTrain, MissingCacheShardOnOneRankStopsTheJob) {
  SKIP_WITHOUT_MPI();
  const fs::path a = test_dir() / "cache_site_a", b = test_dir() / "cache_site_b";
  fs::create_directories(a);
  fs::create_directories(b);
  const Launch c = launch(0, "cache-oracle --data " + data_yaml() + " --oracle builtin --imgsz 224 --out " +
                                 (a / "cache").string());
  ASSERT_EQ(c.code, 0) << c.output;
  fs::copy(a / "cache", b / "cache", fs::copy_options::recursive);
  std::string removed;
  for (const auto& e : fs::directory_iterator(b / "cache"))
    if (e.path().extension() != ".json" && e.path().filename().string()[0] != '.' && e.is_regular_file()) {
      removed = e.path().filename().string();
      fs::remove(e.path());
      break;
    }
  ASSERT_FALSE(removed.empty()) << "no shard file in the cache";
  const std::string args = " " + std::string(AUXFT_CLI_EXE) + " train --data " + data_yaml() +
                           " --oracle-cache cache --imgsz 224 --batch 2 --epochs 1 --workers 1 --exist-ok --out " +
                           (test_dir() / "shardless").string();
  const fs::path log = test_dir() / "shardless.txt";
  const std::string cmd = "OMP_NUM_THREADS=1 timeout 300 mpirun --allow-run-as-root --oversubscribe -np 1 -wdir " +
                          a.string() + args + " : -np 1 -wdir " + b.string() + args + " > " + log.string() + " 2>&1";
  const int status = std::system(cmd.c_str());
  std::ifstream in(log);
  const std::string text((std::istreambuf_iterator<char>(in)), {});
  ASSERT_TRUE(WIFEXITED(status)) << text;
  EXPECT_NE(WEXITSTATUS(status), 0) << text;
  EXPECT_NE(WEXITSTATUS(status), 124) << "the job hung until timeout killed it\n" << text;
  EXPECT_NE(text.find("rank 1"), std::string::npos) << text;
  EXPECT_NE(text.find(removed), std::string::npos) << text;
  const size_t e = text.find("auxft: error");
  if (e != std::string::npos) std::fprintf(stderr, "%s\n", text.substr(e, text.find('\n', e) - e).c_str());
}

}  // namespace
