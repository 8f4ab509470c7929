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
#include "datasets/synth_world_v2.h"

namespace auxft::datasets::synth {

struct ScaleConfig {
  World world = World::kV1;
  int train = 0, validation = 0, test = 0;  // OpenImages-layout images per split
  int instance_pool = 0;                    // pre-training instances per class
  std::vector<std::pair<int, int>> sizes;   // (width, height) choices
  // Object height / short image side: pre-training, POD support, POD validation scenes.
  double oi_min = 0.18, oi_max = 0.5, support_min = 0.3, support_max = 0.6, val_min = 0.2, val_max = 0.4;
  double pod_rotation_deg = 30;  // POD objects' rotation range (+-; balls any)
};
// Throws std::invalid_argument on an unknown world or a scale the world lacks
// (v1: small, full; v2: small, paper).
ScaleConfig scale_config(const std::string& scale, const std::string& world = "v1");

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
