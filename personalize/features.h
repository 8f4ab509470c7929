// Per-image feature extraction for personalization (auxft.md §4.1-4.2):
// one pass of the detector (and of what the chosen features need) over a
// letterboxed image, then one DDFP vector per box.
//
//   kind           map pooled by DDFP                         dim
//   auxft          Translator R1 on the oracle grid           384
//   last           P5 (stride-32 Detect input)                C5 (256 for n)
//   concat         P3, P4, P5 each on its own grid, joined    C3+C4+C5 (448)
//   oracle-single  the oracle on the whole x/255 image        384 (always mean)
//   oracle-multi   the oracle on each box crop, resized to    384
//                  224x224 with nearest (torch's default),
//                  mean of its patch tokens
// With pool mean_std the dims double (not for the oracles, which always mean-pool).
// The oracle variants take their boxes from the same detector (the
// reference uses its base detector). Runs under no-grad, eval mode.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "core/tensor.h"
#include "oracle/oracle.h"
#include "nn/yolo/postprocess.h"
#include "personalize/auxft_model.h"
#include "personalize/ddfp.h"

namespace auxft::personalize {

enum class FeatureKind { auxft, last, concat, oracle_single, oracle_multi };
FeatureKind parse_feature_kind(const std::string& s);  // "auxft", "last", "concat", "oracle-single", "oracle-multi"
std::string to_string(FeatureKind k);
bool needs_oracle(FeatureKind k);

struct FeatureOptions {
  FeatureKind kind = FeatureKind::auxft;
  PoolMode pool = PoolMode::mean;
  bool exclusive_end = false;   // the paper's [x0, x1) DDFP instead of the reference's
  int64_t crop_size = 224;      // oracle-multi crop side
  // --mask_extra: before NMS, zero the scores of every class not listed here
  // (the reference uses the evaluation set's valid_coarse); empty = keep all.
  std::vector<int> keep_classes;
};

class FeatureExtractor {
 public:
  // oracle: required for the oracle kinds (not owned); the model must have a
  // Translator for auxft. Throws std::invalid_argument otherwise.
  FeatureExtractor(AuxftModel& model, const FeatureOptions& opt, nn::Oracle* oracle = nullptr);

  // Runs the detector (+ Translator / oracle) on x [1, 3, S, S] float32 RGB
  // in [0, 1]; returns the NMS detections in input pixels (not clipped).
  std::vector<nn::Detection> run(const Tensor& x, const nn::NmsOptions& nms);
  // The DDFP vector of a box of the last run. oracle-multi rounds the box
  // outward to whole pixels first, IN PLACE, as the reference does to the
  // boxes it later scores.
  std::vector<float> vector(PixelBox& box);
  int64_t dim() const;
  const FeatureOptions& options() const { return opt_; }

 private:
  AuxftModel& model_;
  FeatureOptions opt_;
  nn::Oracle* oracle_;
  Tensor x_;                   // last input
  std::vector<Tensor> maps_;   // contiguous (1, C, h, w) maps the kind pools
  Tensor crop_;                // reused oracle-multi crop buffer
};

}  // namespace auxft::personalize
