// Shared by the oracle cache tests: a small noisy dataset (8 train + 3 val
// images of assorted sizes), the built-in oracle at imgsz 56 (a 4x4 grid),
// shards of 3 images (11 images -> 4 shards), and folder comparisons.
#pragma once

#include <gtest/gtest.h>

#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/random.h"
#include "oracle/oracle_cache.h"
#include "tests/support/data_test_util.h"
#include "oracle/oracle_builtin.h"

namespace auxft::oracle::testing {

using namespace auxft::data::testing;  // fresh_dir, write_text, fs, ... (tests/support/data_test_util.h)

constexpr int kImgsz = 56;

// A noisy, structured w x h image (so that features vary per cell).
inline void write_noise_image(const fs::path& p, int w, int h, uint64_t seed) {
  fs::create_directories(p.parent_path());
  Generator g(seed);
  cv::Mat m(h, w, CV_8UC3);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      for (int c = 0; c < 3; ++c)
        m.at<cv::Vec3b>(y, x)[c] = static_cast<uint8_t>(((x * (c + 1) + y * (3 - c)) * 3 + g.randint(60)) % 256);
  ASSERT_TRUE(cv::imwrite(p.string(), m)) << p;
}

// data.yaml with 8 train and 3 val images of assorted sizes.
inline fs::path make_dataset(const fs::path& root) {
  for (int i = 0; i < 8; ++i)
    write_noise_image(root / "images/train" / numbered("t", i).append(".png"), 40 + 9 * i, 70 - 4 * i, i);
  for (int i = 0; i < 3; ++i)
    write_noise_image(root / "images/val" / numbered("v", i).append(".png"), 60, 30 + 10 * i, 100 + i);
  write_text(root / "data.yaml", "path: .\ntrain: images/train\nval: images/val\nnames: ['thing']\n");
  return root / "data.yaml";
}

inline CacheConfig make_config(const Oracle& o) {
  CacheConfig c;
  c.oracle = o.info();
  c.imgsz = kImgsz;
  c.shard_size = 3;
  return c;
}

inline CacheWriteOptions quiet_options() {
  CacheWriteOptions opt;
  opt.progress = false;
  return opt;
}

inline std::map<std::string, std::string> dir_contents(const fs::path& dir) {
  std::map<std::string, std::string> out;
  for (const auto& e : fs::directory_iterator(dir)) out[e.path().filename().string()] = read_text(e.path());
  return out;
}

inline void expect_identical_dirs(const fs::path& a, const fs::path& b) {
  const auto da = dir_contents(a), db = dir_contents(b);
  std::vector<std::string> na, nb;
  for (const auto& [k, v] : da) na.push_back(k);
  for (const auto& [k, v] : db) nb.push_back(k);
  ASSERT_EQ(na, nb);
  for (const auto& [k, v] : da) EXPECT_TRUE(v == db.at(k)) << k << " differs";
}

inline void expect_has(const std::string& text, const std::string& part) {
  EXPECT_NE(text.find(part), std::string::npos) << "'" << part << "' not in: " << text;
}

// The CacheError message of fn(), or "" (with a test failure) when it does not throw one.
template <typename Fn>
std::string cache_error_of(Fn&& fn) {
  try {
    fn();
  } catch (const CacheError& e) {
    return e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "not a CacheError: " << e.what();
    return e.what();
  }
  ADD_FAILURE() << "no error";
  return "";
}

inline nlohmann::json read_manifest(const fs::path& cache) {
  return nlohmann::json::parse(read_text(cache / "manifest.json"));
}
inline void write_manifest(const fs::path& cache, const nlohmann::json& m) {
  write_text(cache / "manifest.json", m.dump(1));
}

struct Fixture {
  fs::path root, yaml;
  std::vector<CacheImage> images;
  std::string data_root;
  BuiltinOracle oracle;
  CacheConfig cfg;
  CacheWriteOptions opt;
  explicit Fixture(const fs::path& dir, std::vector<std::string> splits = {"train", "val"}) {
    root = dir / "ds";
    yaml = make_dataset(root);
    images = plan_cache_images(yaml.string(), splits, &data_root);
    cfg = make_config(oracle);
    opt = quiet_options();
    opt.data_yaml = yaml.string();
    opt.data_root = data_root;
    opt.splits = splits;
  }
};

}  // namespace auxft::oracle::testing
