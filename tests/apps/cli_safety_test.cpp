// The auxft CLI run as a child process: every --threads / --workers option
// rejects an out-of-range count with a CLI error (exit code 105, the CLI11
// ValidationError code) instead of a SIGSEGV in libgomp or an abort; detect on
// a folder with a degenerate image names it and goes on; option values that
// are not numbers are named instead of "stoi" / "stof", a missing metadata key
// is not a "map::at".
#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "nn/safetensors.h"
#include "nn/yolo/yolov8.h"
#include "nn/yolo/yolov8_io.h"
#include "tests/apps/cli_run.h"
#include "tests/support/temp_dirs.h"
#include "tests/support/tiny_models.h"

namespace {

namespace fs = std::filesystem;

using auxft::testing::CliRun;
using auxft::testing::run_cli;

fs::path fresh_dir(const std::string& name) { return auxft::testing::fresh_process_temp_dir("auxft_cli_" + name); }

// A tiny random YOLOv8n (2 classes) in the ultralytics safetensors layout.
fs::path write_tiny_weights(const fs::path& dir) {
  const fs::path p = dir / "tiny.safetensors";
  auxft::nn::YoloV8 m({'n', 2, 0, true});
  auxft::nn::save_weights(m, p.string(), auxft::nn::yolov8_metadata(m));
  return p;
}

void write_image(const fs::path& p, int w, int h) {
  ASSERT_TRUE(cv::imwrite(p.string(), cv::Mat(h, w, CV_8UC3, cv::Scalar(40, 90, 160)))) << p;
}

void expect_cli_error(const CliRun& r, const std::string& message) {
  EXPECT_FALSE(r.signalled) << "killed by signal " << r.signal << "\n" << r.output;
  EXPECT_EQ(r.code, 105) << r.output;  // CLI::ExitCodes::ValidationError
  EXPECT_NE(r.output.find(message), std::string::npos) << r.output;
}

TEST(CliThreads, DetectRejectsTooManyThreads) {
  const fs::path dir = fresh_dir("detect_threads");
  const fs::path weights = write_tiny_weights(dir);
  write_image(dir / "a.jpg", 64, 48);
  const CliRun r = run_cli({"detect", "--weights", weights.string(), "--source", (dir / "a.jpg").string(), "--imgsz",
                         "64", "--out", (dir / "out").string(), "--threads", "100000"},
                        dir);
  expect_cli_error(r, "--threads: 100000 is out of range: must be between 0 and 256");
  expect_cli_error(run_cli({"detect", "--weights", weights.string(), "--source", dir.string(), "--threads", "many"}, dir),
                   "--threads: 'many' is not an integer");
}

TEST(CliThreads, EveryCommandWithThreadsOrWorkersRejectsTooMany) {
  const fs::path dir = fresh_dir("all_threads");
  const fs::path file = dir / "any.txt";  // ExistingFile options only need a file
  std::ofstream(file) << "x";
  const std::string f = file.string(), out = (dir / "out").string();
  const std::vector<std::vector<std::string>> commands = {
      {"eval", "fewshot", "--model", f, "--root", out, "--threads", "100000"},
      {"personalize", "detect", "--model", f, "--store", f, "--source", f, "--threads", "100000"},
      {"personalize", "enroll", "--model", f, "--store", f, "--image", f, "--threads", "100000"},
      {"cache-oracle", "--data", f, "--out", out, "--threads", "100000"},
      {"data", "synth", "--out", out, "--threads", "100000"},
      {"train", "--data", f, "--workers", "100000"},
  };
  for (const auto& args : commands) {
    SCOPED_TRACE(args[0] + " " + args[1]);
    const std::string flag = args[args.size() - 2];
    expect_cli_error(run_cli(args, dir), flag + ": 100000 is out of range: must be between 0 and 256");
  }
  EXPECT_FALSE(fs::exists(out));  // nothing ran
}

TEST(CliDetect, FolderWithAThinImageNamesItAndDetectsTheRest) {
  const fs::path dir = fresh_dir("detect_thin");
  const fs::path weights = write_tiny_weights(dir);
  fs::create_directories(dir / "src");
  write_image(dir / "src" / "a_good.jpg", 64, 48);
  write_image(dir / "src" / "b_thin.png", 4000, 1);
  const fs::path out = dir / "out";
  const CliRun r = run_cli({"detect", "--weights", weights.string(), "--source", (dir / "src").string(), "--imgsz", "64",
                         "--conf", "0.9", "--out", out.string()},
                        dir);
  EXPECT_FALSE(r.signalled) << r.output;
  EXPECT_EQ(r.code, 0) << r.output;  // as for a corrupt JPEG: skipped, the run succeeds
  EXPECT_NE(r.output.find("b_thin.png: skipped: cannot use image"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("1 image(s) skipped:"), std::string::npos) << r.output;
  EXPECT_TRUE(fs::exists(out / "labels" / "a_good.txt")) << r.output;
  EXPECT_TRUE(fs::exists(out / "a_good.jpg")) << r.output;
  EXPECT_FALSE(fs::exists(out / "labels" / "b_thin.txt"));
}

TEST(CliValues, NonNumericShotsAreNamed) {
  const fs::path dir = fresh_dir("shots");
  const fs::path weights = write_tiny_weights(dir);
  const CliRun r = run_cli({"eval", "fewshot", "--model", weights.string(), "--root", dir.string(), "--shots", "1,five"},
                        dir);
  EXPECT_FALSE(r.signalled) << r.output;
  EXPECT_EQ(r.code, 1) << r.output;
  EXPECT_NE(r.output.find("auxft: error: --shots: 'five' is not an integer"), std::string::npos) << r.output;
}

// --query-gt-boxes adds the gt-top1 column to the table and the CSV; without
// it the output has none.
TEST(CliEval, QueryGtBoxesAddsTheColumnOnlyWhenGiven) {
  const fs::path dir = fresh_dir("eval_gt");
  const fs::path weights = write_tiny_weights(dir);
  const CliRun synth = run_cli({"data", "synth", "--out", (dir / "synth").string(), "--quiet", "--threads", "2"}, dir);
  ASSERT_EQ(synth.code, 0) << synth.output;
  const std::vector<std::string> base{"eval",      "fewshot", "--model", weights.string(), "--root",
                                      (dir / "synth").string(), "--features", "last", "--episodes", "2",
                                      "--imgsz",   "64",      "--quiet", "--threads", "2", "--single-model"};
  for (bool flag : {false, true}) {
    SCOPED_TRACE(flag ? "--query-gt-boxes" : "default");
    std::vector<std::string> args = base;
    const fs::path csv = dir / (flag ? "gt.csv" : "plain.csv");
    args.insert(args.end(), {"--csv", csv.string()});
    if (flag) args.push_back("--query-gt-boxes");
    const CliRun r = run_cli(args, dir);
    EXPECT_FALSE(r.signalled) << r.output;
    ASSERT_EQ(r.code, 0) << r.output;
    std::ifstream in(csv);
    const std::string text(std::istreambuf_iterator<char>(in), {});
    EXPECT_EQ(r.output.find("gt-top1 %") != std::string::npos, flag) << r.output;
    EXPECT_EQ(text.find(",acc_std,gt_top1_mean,gt_top1_std,ms_query_mean,") != std::string::npos, flag) << text;
    EXPECT_EQ(text.find("gt_top1") != std::string::npos, flag) << text;
  }
}

TEST(CliValues, NonNumericBoxIsNamed) {
  const fs::path dir = fresh_dir("box");
  const fs::path weights = write_tiny_weights(dir);
  write_image(dir / "a.jpg", 64, 48);
  const CliRun r = run_cli({"personalize", "enroll", "--model", weights.string(), "--store", (dir / "s.json").string(),
                            "--image", (dir / "a.jpg").string(), "--features", "last", "--box", "1,2,x,4", "--name",
                            "mug"},
                           dir);
  EXPECT_FALSE(r.signalled) << r.output;
  EXPECT_EQ(r.code, 1) << r.output;
  EXPECT_NE(r.output.find("auxft: error: --box '1,2,x,4': 'x' is not a number"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(dir / "s.json"));
}

// Re-exporting an export whose metadata lacks a key the summary prints (an
// older or hand-edited file): the summary says "(not set)" instead of the run
// failing with "map::at" after the file was written.
TEST(CliValues, ExportSummaryOfAFileWithoutAnOracleKey) {
  const fs::path dir = fresh_dir("export_keys");
  const fs::path weights = write_tiny_weights(dir), first = dir / "first.safetensors";
  CliRun r = run_cli({"export", "--weights", weights.string(), "--out", first.string()}, dir);
  ASSERT_EQ(r.code, 0) << r.output;
  auxft::nn::SafetensorsFile f = auxft::nn::read_safetensors(first.string());
  ASSERT_EQ(f.metadata.erase("oracle"), 1u);
  const fs::path stripped = dir / "stripped.safetensors", second = dir / "second.safetensors";
  auxft::nn::write_safetensors(stripped.string(), f.tensors, f.metadata);
  r = run_cli({"export", "--weights", stripped.string(), "--out", second.string()}, dir);
  EXPECT_FALSE(r.signalled) << r.output;
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("oracle        (not set)"), std::string::npos) << r.output;
  EXPECT_TRUE(fs::exists(second));
}

}  // namespace

// personalize detect on a folder: an image that cannot be used is named and
// skipped, the others are processed, and a folder where nothing could be
// processed is an error (it used to exit 0 with no output at all).
TEST(CliPersonalize, DetectFolderNamesSkippedImagesAndFailsWhenNoneIsUsable) {
  const fs::path dir = fresh_dir("personal_skip");
  const fs::path weights = write_tiny_weights(dir), store = dir / "store.json";
  write_image(dir / "enroll.jpg", 64, 48);
  CliRun r = run_cli({"personalize", "enroll", "--model", weights.string(), "--store", store.string(), "--image",
                      (dir / "enroll.jpg").string(), "--box", "8,8,40,40", "--name", "my thing", "--coarse", "0",
                      "--features", "last", "--imgsz", "64"},
                     dir);
  ASSERT_EQ(r.code, 0) << r.output;
  fs::create_directories(dir / "src");
  write_image(dir / "src" / "a_good.jpg", 64, 48);
  std::ofstream(dir / "src" / "b_corrupt.jpg") << "not a jpeg";
  write_image(dir / "src" / "c_thin.png", 4000, 1);  // usable: the personalizer letterboxes it to a 1-pixel row
  const fs::path out = dir / "out";
  r = run_cli({"personalize", "detect", "--model", weights.string(), "--store", store.string(), "--source",
               (dir / "src").string(), "--imgsz", "64", "--out", out.string()},
              dir);
  EXPECT_FALSE(r.signalled) << r.output;
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("b_corrupt.jpg: skipped:"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("1 of 3 images skipped"), std::string::npos) << r.output;
  EXPECT_TRUE(fs::exists(out / "a_good.jpg")) << r.output;
  EXPECT_TRUE(fs::exists(out / "c_thin.png")) << r.output;
  EXPECT_FALSE(fs::exists(out / "b_corrupt.jpg"));

  fs::create_directories(dir / "bad");
  std::ofstream(dir / "bad" / "x.jpg") << "not a jpeg";
  r = run_cli({"personalize", "detect", "--model", weights.string(), "--store", store.string(), "--source",
               (dir / "bad").string(), "--imgsz", "64", "--out", (dir / "out_bad").string()},
              dir);
  EXPECT_FALSE(r.signalled) << r.output;
  EXPECT_NE(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("x.jpg: skipped:"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("no image could be processed"), std::string::npos) << r.output;
  fs::remove_all(dir);
}

namespace {

// A yolov8n of 2 classes ("cat", "dog") whose class-0 scores sit near 0.5
// (many boxes at conf 0.25), whose class 1 never scores, and whose boxes are
// about 2 strides wide (DFL bin 1), most inside the image.
fs::path write_scoring_weights(const fs::path& dir) {
  return auxft::testing::write_tiny_detector(dir, "scoring.safetensors");
}

std::string file_bytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

}  // namespace

// personalize detect and detect run one predict pipeline: on an image whose
// long side is --imgsz the two letterboxes make the same canvas, so the boxes
// (and, with the store's instance on the class that never scores, the
// labels) are the same and the annotated images are byte for byte equal.
TEST(CliPersonalize, DetectDrawsTheBoxesOfDetect) {
  const fs::path dir = fresh_dir("personal_vs_detect");
  const fs::path weights = write_scoring_weights(dir), store = dir / "store.json";
  fs::create_directories(dir / "src");
  cv::Mat img(48, 64, CV_8UC3, cv::Scalar(40, 90, 160));  // padded by 8 above and below
  img(cv::Rect(30, 10, 28, 30)).setTo(cv::Scalar(0, 0, 255));
  ASSERT_TRUE(cv::imwrite((dir / "src" / "a.png").string(), img));
  CliRun r = run_cli({"personalize", "enroll", "--model", weights.string(), "--store", store.string(), "--image",
                      (dir / "src" / "a.png").string(), "--box", "8,8,40,40", "--name", "my dog", "--coarse", "1",
                      "--features", "last", "--imgsz", "64"},
                     dir);
  ASSERT_EQ(r.code, 0) << r.output;
  r = run_cli({"detect", "--weights", weights.string(), "--source", (dir / "src").string(), "--imgsz", "64", "--out",
               (dir / "detect").string()},
              dir);
  ASSERT_EQ(r.code, 0) << r.output;
  r = run_cli({"personalize", "detect", "--model", weights.string(), "--store", store.string(), "--source",
               (dir / "src").string(), "--imgsz", "64", "--out", (dir / "personal").string()},
              dir);
  ASSERT_EQ(r.code, 0) << r.output;
  const std::string labels = file_bytes(dir / "detect" / "labels" / "a.txt");
  const auto boxes = std::count(labels.begin(), labels.end(), '\n');
  EXPECT_GT(boxes, 0) << "nothing detected: the comparison below would be vacuous";
  size_t cats = 0;
  for (size_t at = r.output.find(" cat "); at != std::string::npos; at = r.output.find(" cat ", at + 1)) ++cats;
  EXPECT_EQ(static_cast<int64_t>(cats), boxes) << r.output;
  const std::string a = file_bytes(dir / "detect" / "a.png"), b = file_bytes(dir / "personal" / "a.png");
  ASSERT_FALSE(a.empty());
  EXPECT_TRUE(a == b) << "personalize detect drew other boxes than detect";
  EXPECT_FALSE(a == file_bytes(dir / "src" / "a.png"));  // boxes were drawn at all
}
