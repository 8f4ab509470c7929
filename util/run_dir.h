// The ultralytics run-directory rule (ecosystem.md §1.4): "runs/detect/train" is
// itself when absent (or with exist_ok), else the first free "train2", "train3", ...
// One rule for `train`, `detect` and `personalize detect`.
#pragma once

#include <filesystem>

namespace auxft::util {

// Throws std::runtime_error when no free name is found below exp99999.
std::filesystem::path increment_run_dir(const std::filesystem::path& base, bool exist_ok);

}  // namespace auxft::util
