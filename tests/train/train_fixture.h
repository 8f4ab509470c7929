// A tiny detection data set for trainer tests: n images of 224x224 with one
// or two large, plainly coloured shapes (class 0 = filled circle, 1 = filled
// square, 2 = triangle) on a textured background, in the YOLO layout with a
// data.yaml whose train and val splits are the same images; and its
// built-in-oracle cache; and the small training runs the trainer tests share.
#pragma once

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "core/random.h"
#include "tests/support/temp_dirs.h"
#include "oracle/oracle_cache.h"
#include "oracle/oracle.h"
#include "train/trainer.h"

namespace auxft::train::testing {

inline std::string make_shapes_dataset(const std::filesystem::path& dir, int n, uint64_t seed) {
  namespace fs = std::filesystem;
  fs::create_directories(dir / "images");
  fs::create_directories(dir / "labels");
  Generator g(seed);
  for (int i = 0; i < n; ++i) {
    cv::Mat img(224, 224, CV_8UC3);
    for (int y = 0; y < 224; ++y)
      for (int x = 0; x < 224; ++x)
        img.at<cv::Vec3b>(y, x) = cv::Vec3b(static_cast<uchar>(90 + 40 * ((x / 16 + y / 16) % 2)),
                                            static_cast<uchar>(100 + g.uniform(0, 20)), 110);
    std::ofstream lab(dir / "labels" / ("img" + std::to_string(i) + ".txt"));
    const int objects = 1 + static_cast<int>(g.randint(2));
    for (int k = 0; k < objects; ++k) {
      const int cls = static_cast<int>(g.randint(3));
      const double w = g.uniform(50, 80), h = cls == 0 ? w : g.uniform(50, 80);
      // Left and right halves, so two objects never overlap.
      const double cx = (k == 0 ? 56.0 : 168.0) + g.uniform(-8, 8), cy = g.uniform(60, 164);
      const cv::Scalar colour(40 + 80 * cls, 200 - 60 * cls, 60 + 50 * k);
      if (cls == 0) {
        cv::circle(img, {static_cast<int>(cx), static_cast<int>(cy)}, static_cast<int>(w / 2), colour, -1);
      } else if (cls == 1) {
        cv::rectangle(img, cv::Point(static_cast<int>(cx - w / 2), static_cast<int>(cy - h / 2)),
                      cv::Point(static_cast<int>(cx + w / 2), static_cast<int>(cy + h / 2)), colour, -1);
      } else {
        std::vector<cv::Point> tri{{static_cast<int>(cx), static_cast<int>(cy - h / 2)},
                                   {static_cast<int>(cx - w / 2), static_cast<int>(cy + h / 2)},
                                   {static_cast<int>(cx + w / 2), static_cast<int>(cy + h / 2)}};
        cv::fillConvexPoly(img, tri, colour);
      }
      lab << cls << " " << cx / 224 << " " << cy / 224 << " " << w / 224 << " " << h / 224 << "\n";
    }
    cv::imwrite((dir / "images" / ("img" + std::to_string(i) + ".png")).string(), img);
  }
  const fs::path yaml = dir / "data.yaml";
  std::ofstream(yaml) << "path: " << dir.string() << "\ntrain: images\nval: images\nnames:\n  0: circle\n  1: square\n  2: triangle\n";
  return yaml.string();
}

inline std::string cache_builtin_oracle(const std::string& yaml, const std::filesystem::path& cache_dir, int imgsz) {
  auto oracle = oracle::make_oracle("builtin");
  oracle::CacheConfig cfg;
  cfg.oracle = oracle->info();
  cfg.imgsz = imgsz;
  oracle::CacheWriteOptions wo;
  wo.progress = false;
  wo.data_yaml = yaml;
  wo.splits = {"train", "val"};
  std::string root;
  auto images = oracle::plan_cache_images(yaml, {"train", "val"}, &root);
  wo.data_root = root;
  oracle::write_oracle_cache(cache_dir.string(), cfg, images, *oracle, wo);
  return cache_dir.string();
}

// A data set of n images and its oracle cache at imgsz, made once per test process.
struct TrainerFixture {
  std::filesystem::path dir;
  std::string yaml, cache;
  int imgsz = 224;
};

inline const TrainerFixture& trainer_fixture(int n, int imgsz = 224) {
  static std::map<std::pair<int, int>, TrainerFixture> made;
  auto it = made.find({n, imgsz});
  if (it != made.end()) return it->second;
  TrainerFixture f;
  f.dir = std::filesystem::path(::testing::TempDir()) /
          ("trainer_fixture_" + std::to_string(n) + "_" + std::to_string(imgsz) + "_" + std::to_string(::getpid()));
  std::filesystem::remove_all(f.dir);
  auxft::testing::remove_at_exit(f.dir);  // with its runs a fixture reaches ~0.7 GB
  f.yaml = make_shapes_dataset(f.dir / "data", n, 7);
  f.cache = cache_builtin_oracle(f.yaml, f.dir / "cache", imgsz);
  f.imgsz = imgsz;
  return made.emplace(std::make_pair(n, imgsz), f).first->second;
}

// A quiet small run of the fixture in <fixture>/runs/<name> (reused: exist_ok).
inline TrainOptions small_run(const TrainerFixture& f, const std::string& name) {
  TrainOptions o;
  o.data = f.yaml;
  o.oracle_cache = f.cache;
  o.imgsz = f.imgsz;
  o.batch = 8;
  o.workers = 1;
  o.warmup_iters = 0;
  o.out = (f.dir / "runs" / name).string();
  o.exist_ok = true;
  return o;
}

// What train(o) throws as std::invalid_argument ("" when it does not).
inline std::string invalid_argument_of(const TrainOptions& o) {
  try {
    train(o);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

}  // namespace auxft::train::testing
