// The loader's oracle hook for training: looks every image of a split up in
// the oracle feature cache and returns its target [C, h, w] (float32) for the
// image as served. A mirrored image gets the exact target of the mirrored
// image when the cache's oracle has one (the built-in oracle,
// oracle/builtin_mirror.h); for other oracles (DINOv2) the flip must be off:
// the hook throws std::logic_error when asked for a mirrored target.
// Throws naming the image when its entry is missing or stale, and naming the
// cache when it was computed at another image size.
#pragma once

#include <string>

#include "data/loader.h"
#include "data/yolo_dataset.h"

namespace auxft::oracle {

data::OracleFn make_oracle_targets(const std::string& cache_dir, const data::YoloDataset& ds, const std::string& split,
                                   int64_t imgsz);

}  // namespace auxft::oracle
