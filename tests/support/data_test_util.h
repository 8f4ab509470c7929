// Small helpers for the data tests: fresh temp folders, files, test images.
#pragma once

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>

#include "tests/support/temp_dirs.h"

namespace auxft::data::testing {

namespace fs = std::filesystem;

// An empty folder named after the running test (removed first if present).
inline fs::path fresh_dir(const std::string& tag = "") {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  fs::path p = fs::path(::testing::TempDir()) /
               ("auxft_data_" + std::string(info->test_suite_name()) + "_" + info->name() + tag + "_" +
                std::to_string(::getpid()));
  fs::remove_all(p);
  fs::create_directories(p);
  auxft::testing::remove_at_exit(p);
  return p;
}

inline void write_text(const fs::path& p, const std::string& text) {
  fs::create_directories(p.parent_path());
  std::ofstream(p, std::ios::binary) << text;
}

inline std::string read_text(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

// A w x h JPEG/PNG (by extension) filled with a colour plus a marker square.
inline void write_image(const fs::path& p, int w, int h, cv::Scalar bg = {40, 90, 160}) {
  fs::create_directories(p.parent_path());
  cv::Mat m(h, w, CV_8UC3, bg);
  cv::rectangle(m, cv::Rect(w / 4, h / 4, w / 4 + 1, h / 4 + 1), cv::Scalar(250, 250, 250), cv::FILLED);
  ASSERT_TRUE(cv::imwrite(p.string(), m)) << p;
}

// prefix + i, built with append (GCC 12 warns falsely on "x" + std::string).
inline std::string numbered(const char* prefix, int i) { return std::string(prefix).append(std::to_string(i)); }

// `mib` MiB of `byte` and no newline, written 1 MiB at a time: one line
// longer than any reader's line bound.
inline void write_newline_free_file(const fs::path& p, int mib, char byte) {
  fs::create_directories(p.parent_path());
  std::ofstream out(p, std::ios::binary);
  const std::string chunk(1 << 20, byte);
  for (int i = 0; i < mib; ++i) out << chunk;
}

// Cuts a file to `keep` bytes (a truncated download).
inline void truncate_file(const fs::path& p, size_t keep) {
  std::string s = read_text(p);
  s.resize(std::min(keep, s.size()));
  write_text(p, s);
}

}  // namespace auxft::data::testing
