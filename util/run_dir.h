// The ultralytics run-directory rule (ecosystem.md §1.4): "runs/detect/train" is
// itself when absent (or with exist_ok), else the first free "train2", "train3", ...
// One rule for `train`, `detect` and `personalize detect`.
#pragma once

#include <filesystem>

namespace auxft::util {

// Throws std::runtime_error when no free name is found below exp99999.
std::filesystem::path increment_run_dir(const std::filesystem::path& base, bool exist_ok);

// create_directories(dir), a failure thrown as std::runtime_error worded like
// every failed write (util/write_error.h): "read-only file system writing <dir>".
void create_output_folder(const std::filesystem::path& dir);

}  // namespace auxft::util
