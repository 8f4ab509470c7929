// issue 15 item 7: a data.yaml whose splits lie outside its dataset root
// (path:) is refused by `auxft val`, `auxft cache-oracle` and `auxft train`
// (whose labels.jpg reads the yaml again), naming the yaml, the path and the
// flag; with --allow-outside-root each command runs to the end.
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "tests/apps/cli_run.h"
#include "tests/support/temp_dirs.h"
#include "tests/support/tiny_models.h"

namespace {

namespace fs = std::filesystem;
using auxft::testing::CliRun;
using auxft::testing::run_cli;

struct OutsideData {
  fs::path dir, yaml;
};

// DIR/ds/data.yaml (path: DIR/ds) whose train and val splits are
// DIR/outside/images: four 64x64 images with one box each.
OutsideData make_outside_data(const std::string& name) {
  const fs::path dir = auxft::testing::fresh_process_temp_dir("auxft_outside_" + name);
  const fs::path out = dir / "outside";
  fs::create_directories(out / "images");
  fs::create_directories(out / "labels");
  fs::create_directories(dir / "ds");
  for (int i = 0; i < 4; ++i) {
    cv::Mat img(64, 64, CV_8UC3, cv::Scalar(110, 110, 110));
    cv::rectangle(img, cv::Point(10 + 4 * i, 12), cv::Point(40 + 4 * i, 44), cv::Scalar(30, 40, 220), -1);
    cv::imwrite((out / "images" / ("im" + std::to_string(i) + ".png")).string(), img);
    std::ofstream(out / "labels" / ("im" + std::to_string(i) + ".txt")) << "0 " << (25 + 4 * i) / 64.0 << " 0.4375 0.47 0.5\n";
  }
  std::ofstream(dir / "ds/data.yaml") << "path: " << (dir / "ds").string()
                                      << "\ntrain: ../outside/images\nval: ../outside/images\nnames:\n  0: box\n";
  return {dir, dir / "ds/data.yaml"};
}

bool has(const std::string& text, const std::string& part) { return text.find(part) != std::string::npos; }

// The refusal: one error naming the yaml, the line of the split, the path and the flag.
void expect_refused(const CliRun& r, const OutsideData& d) {
  EXPECT_FALSE(r.signalled) << r.output;
  EXPECT_EQ(r.code, 1) << r.output;
  EXPECT_TRUE(has(r.output, d.yaml.string() + ":2: split path '../outside/images' is outside the dataset root"))
      << r.output;
  EXPECT_TRUE(has(r.output, "(use --allow-outside-root to allow it)")) << r.output;
}

TEST(OutsideRootCli, ValRefusesASplitOutsideTheRootUnlessAllowed) {
  const OutsideData d = make_outside_data("val");
  const fs::path model = auxft::testing::write_tiny_detector(d.dir);
  const std::vector<std::string> args{"val",       "--model", model.string(), "--data",   d.yaml.string(),
                                      "--imgsz",   "64",      "--batch",      "2",        "--workers",
                                      "1",         "--out",   (d.dir / "val").string(), "--no-plots"};
  expect_refused(run_cli(args, d.dir), d);
  EXPECT_FALSE(fs::exists(d.dir / "val"));
  std::vector<std::string> allowed = args;
  allowed.push_back("--allow-outside-root");
  const CliRun r = run_cli(allowed, d.dir);
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_TRUE(has(r.output, "'val', 4 images at 64")) << r.output;
  EXPECT_TRUE(fs::exists(d.dir / "val/metrics.json")) << r.output;
}

TEST(OutsideRootCli, CacheOracleRefusesASplitOutsideTheRootUnlessAllowed) {
  const OutsideData d = make_outside_data("cache");
  const fs::path cache = d.dir / "cache";
  const std::vector<std::string> args{"cache-oracle", "--data",  d.yaml.string(), "--oracle", "builtin", "--imgsz",
                                      "56",           "--out",   cache.string(),  "--splits", "train",   "--threads",
                                      "1"};
  expect_refused(run_cli(args, d.dir), d);
  EXPECT_FALSE(fs::exists(cache / "manifest.json"));
  std::vector<std::string> allowed = args;
  allowed.push_back("--allow-outside-root");
  const CliRun r = run_cli(allowed, d.dir);
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_TRUE(has(r.output, "4 images in 1 shards: 4 computed")) << r.output;
  std::ifstream in(cache / "manifest.json");
  const std::string manifest(std::istreambuf_iterator<char>(in), {});
  // Outside the root the keys are absolute paths (oracle/oracle_cache.h cache_key).
  EXPECT_TRUE(has(manifest, "\"" + (d.dir / "outside/images/im3.png").string() + "\"")) << manifest;
}

// labels.jpg is drawn from the yaml read again (train/plot_labels.h): it
// must be read with the run's --allow-outside-root too.
TEST(OutsideRootCli, TrainRefusesASplitOutsideTheRootUnlessAllowedAndDrawsItsLabels) {
  const OutsideData d = make_outside_data("train");
  const fs::path project = d.dir / "runs";
  const std::vector<std::string> args{"train",   "data=" + d.yaml.string(), "imgsz=64", "batch=4", "epochs=1",
                                      "distill=false", "workers=0", "max_batches=1", "project=" + project.string()};
  expect_refused(run_cli(args, d.dir), d);
  std::vector<std::string> allowed = args;
  allowed.push_back("--allow-outside-root");
  const CliRun r = run_cli(allowed, d.dir);
  ASSERT_EQ(r.code, 0) << r.output;
  const cv::Mat labels = cv::imread((project / "train/labels.jpg").string());
  EXPECT_FALSE(labels.empty()) << r.output;
  EXPECT_TRUE(fs::exists(project / "train/weights/last.safetensors")) << r.output;
}

}  // namespace
