// Internal helpers shared by the synthetic generator's two parts
// (datasets/synth.cpp: OpenImages layout, datasets/synth_pod.cpp: POD layout).
#pragma once

#include <opencv2/core.hpp>

#include <atomic>
#include <cstdint>
#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "datasets/remap.h"
#include "datasets/synth.h"

namespace auxft::datasets::synth {

struct ScaleConfig {
  int train = 0, validation = 0, test = 0;  // OpenImages-layout images per split
  int instance_pool = 0;                    // pre-training instances per class
  std::vector<std::pair<int, int>> sizes;   // (width, height) choices
};
ScaleConfig scale_config(const std::string& scale);  // throws on an unknown scale

// Runs f(i) for every i in [0, n) on `threads` threads (each i exactly once),
// clamped to [1, min(n, util::kMaxThreads)]; fewer if the system refuses one.
// Rethrows the first exception after all threads stop.
void parallel_items(int64_t n, int threads, const std::function<void(int64_t)>& f);

// JPEG (quality 92) bytes of an image.
std::string encode_jpeg(const cv::Mat& bgr);
// Bytes written atomically; counts into `written` when the file changed.
void write_bytes(const std::string& path, const std::string& bytes, std::atomic<int64_t>& written);
// encode_jpeg + write_bytes.
void write_jpeg(const std::string& path, const cv::Mat& bgr, std::atomic<int64_t>& written);

// The AuXFT target id of a synthetic class (via its first display name), or
// -1 for the distractor. Throws if a non-distractor name is not in the table.
int target_id_of(const ClassRemap& remap, int cls);

// Writes the POD-layout personalization set under dir; fills the report's
// pod_* counts. Part of generate_synth.
void generate_pod(const SynthOptions& opt, const ScaleConfig& sc, const ClassRemap& remap,
                  const std::string& dir, int threads, std::atomic<int64_t>& written, SynthReport& report);

}  // namespace auxft::datasets::synth
