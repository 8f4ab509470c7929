// issue 14 acceptance: `auxft val` on the weights a run saved repeats the
// run's final validation (results.csv's last row, written as %.6g), and both
// write ultralytics' validation pictures; the trainer also writes labels.jpg
// and the first train_batchK.jpg mosaics.
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "tests/apps/cli_run.h"
#include "tests/support/temp_dirs.h"

namespace {

namespace fs = std::filesystem;
using auxft::testing::CliRun;
using auxft::testing::run_cli;

// Ten 64x64 images, each one large square (class 0 red, class 1 blue) on grey.
fs::path make_data(const fs::path& dir) {
  fs::create_directories(dir / "images");
  fs::create_directories(dir / "labels");
  for (int i = 0; i < 10; ++i) {
    cv::Mat img(64, 64, CV_8UC3, cv::Scalar(110, 110, 110));
    const int cls = i % 2, lo = 8 + i % 3, hi = 56 - i % 4;
    cv::rectangle(img, cv::Point(lo, lo), cv::Point(hi, hi), cls ? cv::Scalar(220, 40, 30) : cv::Scalar(30, 40, 220), -1);
    cv::imwrite((dir / "images" / ("im" + std::to_string(i) + ".png")).string(), img);
    const double c = (lo + hi) / 2.0 / 64, s = (hi - lo) / 64.0;
    std::ofstream(dir / "labels" / ("im" + std::to_string(i) + ".txt")) << cls << " " << c << " " << c << " " << s << " " << s << "\n";
  }
  std::ofstream(dir / "data.yaml") << "path: " << dir.string() << "\ntrain: images\nval: images\nnames:\n  0: red\n  1: blue\n";
  return dir / "data.yaml";
}

// results.csv's last row by column name.
std::map<std::string, double> last_row(const fs::path& csv) {
  std::ifstream in(csv);
  std::string header, line, last;
  std::getline(in, header);
  while (std::getline(in, line))
    if (!line.empty()) last = line;
  std::map<std::string, double> row;
  std::stringstream hs(header), vs(last);
  std::string name, value;
  while (std::getline(hs, name, ',') && std::getline(vs, value, ',')) row[name] = std::stod(value);
  return row;
}

// The number after "key": in the "all" object of metrics.json.
double all_value(const std::string& json, const std::string& key) {
  const size_t all = json.find("\"all\"");
  const size_t at = json.find("\"" + key + "\": ", all);
  if (all == std::string::npos || at == std::string::npos) return -1;
  return std::stod(json.substr(at + key.size() + 4));
}

void expect_image(const fs::path& p) {
  const cv::Mat img = cv::imread(p.string());
  ASSERT_FALSE(img.empty()) << p;
  cv::Scalar mean, sd;
  cv::meanStdDev(img, mean, sd);
  EXPECT_GT(sd[0] + sd[1] + sd[2], 1.0) << p << " is blank";
}

TEST(ValCli, val_on_the_saved_weights_repeats_the_final_validation) {
  const fs::path dir = auxft::testing::process_temp_dir("auxft_cli_val");
  const fs::path yaml = make_data(dir / "data");
  CliRun t = run_cli({"train", "--data", yaml.string(), "--no-distill", "--imgsz", "64", "--epochs", "30", "--batch", "2",
                      "--workers", "1", "--out", (dir / "run").string(), "--exist-ok"},
                     dir);
  ASSERT_EQ(t.code, 0) << t.output;
  const fs::path run = dir / "run";
  for (const char* f : {"labels.jpg", "train_batch0.jpg", "train_batch1.jpg", "train_batch2.jpg", "results.png",
                        "confusion_matrix.png", "confusion_matrix_normalized.png", "PR_curve.png", "F1_curve.png",
                        "P_curve.png", "R_curve.png", "val_batch0_labels.jpg", "val_batch0_pred.jpg"})
    expect_image(run / f);
  const auto trained = last_row(run / "results.csv");
  ASSERT_EQ(trained.at("epoch"), 30.0);
  // 150 steps learn these squares: the comparison below is of real scores.
  // (With the reference's averaging of BN statistics, --ema-blend-bn, this
  // run still scores 0 in eval mode: docs/train.md, "EMA modes".)
  EXPECT_GT(trained.at("metrics/mAP50(B)"), 0.5);
  EXPECT_GT(trained.at("metrics/precision(B)"), 0.1);

  CliRun v = run_cli({"val", "--model", (run / "weights" / "last.safetensors").string(), "--data", yaml.string(),
                      "--batch", "2", "--workers", "1", "--out", (dir / "val").string()},
                     dir);
  ASSERT_EQ(v.code, 0) << v.output;
  EXPECT_NE(v.output.find("Instances"), std::string::npos) << v.output;
  EXPECT_NE(v.output.find("Speed: "), std::string::npos) << v.output;
  std::ifstream in(dir / "val" / "metrics.json");
  const std::string json((std::istreambuf_iterator<char>(in)), {});
  // results.csv holds 6 significant digits.
  EXPECT_NEAR(all_value(json, "precision"), trained.at("metrics/precision(B)"), 1e-6) << json;
  EXPECT_NEAR(all_value(json, "recall"), trained.at("metrics/recall(B)"), 1e-6) << json;
  EXPECT_NEAR(all_value(json, "mAP50"), trained.at("metrics/mAP50(B)"), 1e-6) << json;
  EXPECT_NEAR(all_value(json, "mAP50-95"), trained.at("metrics/mAP50-95(B)"), 1e-6) << json;
  EXPECT_EQ(all_value(json, "images"), 10);
  EXPECT_EQ(all_value(json, "instances"), 10);
  for (const char* f : {"metrics.csv", "confusion_matrix.png", "confusion_matrix_normalized.png", "PR_curve.png",
                        "F1_curve.png", "P_curve.png", "R_curve.png", "val_batch0_labels.jpg", "val_batch0_pred.jpg",
                        "val_batch2_pred.jpg"})
    EXPECT_TRUE(fs::exists(dir / "val" / f)) << f;
}

}  // namespace
