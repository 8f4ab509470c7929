// `auxft finetune-head` run as a child process: its help shows the
// reference fine-tune's defaults and offers no distillation options; it
// requires --weights; a one-epoch run records --train-only head with those
// defaults in args.yaml and changes only the class branch model.22.cv3.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "nn/safetensors.h"
#include "nn/yolo/yolov8.h"
#include "nn/yolo/yolov8_io.h"
#include "tests/apps/cli_run.h"
#include "tests/support/temp_dirs.h"

namespace {

namespace fs = std::filesystem;

using auxft::testing::CliRun;
using auxft::testing::run_cli;

fs::path test_dir() { return auxft::testing::process_temp_dir("auxft_cli_finetune"); }

// Two 64x64 images with one box each (classes 0 and 1) and a data.yaml.
std::string write_dataset(const fs::path& dir) {
  fs::create_directories(dir / "images");
  fs::create_directories(dir / "labels");
  for (int i = 0; i < 2; ++i) {
    cv::Mat img(64, 64, CV_8UC3, cv::Scalar(90, 100, 110));
    cv::rectangle(img, cv::Point(16, 16), cv::Point(48, 48), cv::Scalar(200 * i, 60, 200 - 150 * i), -1);
    cv::imwrite((dir / "images" / ("im" + std::to_string(i) + ".png")).string(), img);
    std::ofstream(dir / "labels" / ("im" + std::to_string(i) + ".txt")) << i << " 0.5 0.5 0.5 0.5\n";
  }
  std::ofstream(dir / "data.yaml") << "path: " << dir.string() << "\ntrain: images\nval: images\nnames:\n  0: a\n  1: b\n";
  return (dir / "data.yaml").string();
}

std::string write_weights(const fs::path& dir) {
  const fs::path p = dir / "start.safetensors";
  auxft::nn::YoloV8 m({'n', 2, 0, true});
  auxft::nn::save_weights(m, p.string(), auxft::nn::yolov8_metadata(m));
  return p.string();
}

bool has(const std::string& text, const std::string& part) { return text.find(part) != std::string::npos; }

TEST(FinetuneHeadCli, HelpShowsTheReferenceFinetuneDefaults) {
  const CliRun r = run_cli({"finetune-head", "--help"}, test_dir());
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_TRUE(has(r.output, "--epochs INT:POSITIVE=10")) << r.output;
  EXPECT_TRUE(has(r.output, "--batch INT:POSITIVE=16")) << r.output;
  EXPECT_TRUE(has(r.output, "--warmup-iters INT:NON-NEGATIVE=0")) << r.output;
  EXPECT_TRUE(has(r.output, "--lr FLOAT:FINITE=0.001")) << r.output;
  for (const char* absent : {"--no-distill", "--train-only", "--oracle-cache", "--translator", "--colmap"})
    EXPECT_FALSE(has(r.output, std::string("\n  ") + absent + " ")) << absent << " is offered\n" << r.output;
}

TEST(FinetuneHeadCli, NeedsWeights) {
  const fs::path dir = test_dir() / "needs";
  const std::string yaml = write_dataset(dir);
  const CliRun r = run_cli({"finetune-head", "--data", yaml}, dir);
  EXPECT_NE(r.code, 0) << r.output;
  EXPECT_TRUE(has(r.output, "--weights")) << r.output;
}

TEST(FinetuneHeadCli, TrainsOnlyTheClassBranchWithTheFinetuneDefaults) {
  const fs::path dir = test_dir() / "run";
  const std::string yaml = write_dataset(dir), weights = write_weights(dir);
  const fs::path out = dir / "ft";
  const CliRun r = run_cli({"finetune-head", "--data", yaml, "--weights", weights, "--imgsz", "64", "--epochs", "1",
                            "--batch", "1", "--workers", "1", "--out", out.string(), "--exist-ok"},
                           dir);
  ASSERT_EQ(r.code, 0) << r.output;
  std::ifstream in(out / "args.yaml");
  const std::string args((std::istreambuf_iterator<char>(in)), {});
  for (const char* line : {"train_only: head", "distill: false", "warmup_iters: 0", "decay_norm_and_bias: true",
                           "lr0: 0.001", "weight_decay: 0.0001", "ema: blend", "epochs: 1"})
    EXPECT_TRUE(has(args, line)) << line << "\n" << args;
  const auto before = auxft::nn::read_safetensors(weights, auxft::DType::f64).tensors;
  const auto after = auxft::nn::read_safetensors((out / "weights" / "last.safetensors").string(), auxft::DType::f64);
  ASSERT_EQ(after.tensors.size(), before.size());
  int cv3_changed = 0;
  for (size_t i = 0; i < before.size(); ++i) {
    const std::string& name = before[i].first;
    ASSERT_EQ(after.tensors[i].first, name);
    const bool same = after.tensors[i].second.to_vector() == before[i].second.to_vector();
    if (name.rfind("model.22.cv3", 0) == 0) cv3_changed += !same;
    else EXPECT_TRUE(same) << name << " changed";
  }
  EXPECT_GT(cv3_changed, 0);
}

}  // namespace
