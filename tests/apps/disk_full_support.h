// Shared by the disk-full tests (tests/apps/disk_full_*test.cpp, binary
// disk_tests): their inputs outside the small filesystems, folder snapshots,
// and the checks "refused cleanly, naming the file, nothing changed".
#pragma once

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "nn/yolo/yolov8.h"
#include "nn/yolo/yolov8_io.h"
#include "tests/apps/cli_run.h"
#include "tests/support/small_fs.h"
#include "tests/support/temp_dirs.h"

namespace auxft::testing::disk {


namespace fs = std::filesystem;
using auxft::testing::CliRun;
using auxft::testing::read_bytes;
using auxft::testing::run_cli;
using auxft::testing::SmallFs;
using auxft::testing::temp_files_under;
using Snapshot = std::map<std::string, std::string>;  // relative path -> bytes

inline constexpr const char* kFull = "no space left on device writing ";
inline constexpr const char* kReadOnly = "read-only file system writing ";

// Inputs shared by the tests (outside the small filesystems): a tiny random
// YOLOv8n with 2 classes, two 64x64 images with one box each, their data.yaml.
struct Inputs {
  fs::path dir, weights, image, yaml;
};

inline const Inputs& inputs() {
  static const Inputs in = [] {
    Inputs w;
    w.dir = auxft::testing::process_temp_dir("auxft_disk_full");
    w.weights = w.dir / "tiny.safetensors";
    auxft::nn::YoloV8 m({'n', 2, 0, true});
    auxft::nn::save_weights(m, w.weights.string(), auxft::nn::yolov8_metadata(m));
    fs::create_directories(w.dir / "data" / "images");
    fs::create_directories(w.dir / "data" / "labels");
    for (int i = 0; i < 2; ++i) {
      cv::Mat img(64, 64, CV_8UC3, cv::Scalar(90, 100, 110));
      cv::rectangle(img, cv::Point(16, 16), cv::Point(48, 48), cv::Scalar(200 * i, 60, 200 - 150 * i), -1);
      cv::imwrite((w.dir / "data" / "images" / ("im" + std::to_string(i) + ".png")).string(), img);
      std::ofstream(w.dir / "data" / "labels" / ("im" + std::to_string(i) + ".txt")) << i << " 0.5 0.5 0.5 0.5\n";
    }
    w.image = w.dir / "data" / "images" / "im0.png";
    w.yaml = w.dir / "data" / "data.yaml";
    std::ofstream(w.yaml) << "path: " << (w.dir / "data").string() << "\ntrain: images\nval: images\nnames:\n  0: a\n  1: b\n";
    return w;
  }();
  return in;
}

inline Snapshot snapshot(const fs::path& root) {
  Snapshot s;
  for (const auto& e : fs::recursive_directory_iterator(root))
    if (e.is_regular_file() && e.path().filename() != "filler")
      s[fs::relative(e.path(), root).string()] = read_bytes(e.path());
  return s;
}

// The run failed cleanly, saying `why` about a file under `under`, and left
// `root` exactly as `before` with no temp file.
inline void expect_refused(const CliRun& r, const std::string& why, const fs::path& under, const fs::path& root,
                    const Snapshot& before) {
  EXPECT_FALSE(r.signalled) << "killed by signal " << r.signal << "\n" << r.output;
  EXPECT_NE(r.code, 0) << r.output;
  EXPECT_NE(r.output.find(why + under.string()), std::string::npos) << "expected \"" << why << under.string()
                                                                     << "...\" in:\n" << r.output;
  EXPECT_EQ(r.output.find("bad_alloc"), std::string::npos) << r.output;
  EXPECT_TRUE(temp_files_under(root).empty()) << temp_files_under(root).front();
  const Snapshot after = snapshot(root);
  EXPECT_EQ(after.size(), before.size());
  for (const auto& [name, bytes] : before) {
    auto it = after.find(name);
    ASSERT_NE(it, after.end()) << name << " is gone";
    EXPECT_TRUE(it->second == bytes) << name << " changed";
  }
}

inline void expect_ok(const CliRun& r) {
  ASSERT_FALSE(r.signalled) << r.output;
  ASSERT_EQ(r.code, 0) << r.output;
}

// Runs `args` with room, then on a full (`free_kib` left) and on a read-only
// `small`: both refused, outputs kept.
inline void check_writer(SmallFs& small, const std::vector<std::string>& args, const fs::path& out, int64_t free_kib = 0) {
  const fs::path& cwd = inputs().dir;
  expect_ok(run_cli(args, cwd));
  const Snapshot good = snapshot(small.dir());
  ASSERT_FALSE(good.empty());
  ASSERT_TRUE(small.fill_leaving(free_kib));
  expect_refused(run_cli(args, cwd), kFull, out, small.dir(), good);
  small.remove_filler();
  ASSERT_TRUE(small.set_read_only(true));
  expect_refused(run_cli(args, cwd), kReadOnly, out, small.dir(), good);
}

}  // namespace auxft::testing::disk
