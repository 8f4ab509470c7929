// Per-image feature extraction for personalization (auxft.md §4.1-4.2):
// one pass of the predict pipeline (export/predict.h: forward -> NMS ->
// scale back) over a letterboxed image, plus what the chosen features need,
// then one DDFP vector per box on the network input.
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
// The oracle variants take their boxes from the detector they are given:
// `auxft eval fewshot --base-model` gives them (and last, concat) the base
// detector, as the reference (auxft.md §8.6). Runs under no-grad, eval mode.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "core/tensor.h"
#include "export/detector.h"
#include "export/predict.h"
#include "nn/yolo/postprocess.h"
#include "oracle/oracle.h"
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
  FeatureExtractor(exporting::Detector& model, const FeatureOptions& opt, oracle::Oracle* oracle = nullptr);

  // Runs the pipeline's forward, NMS (after keep_classes) and scale back on
  // the input (x [1, 3, S, S] float32 RGB in [0, 1]), with the Translator /
  // oracle the kind needs. The boxes the vectors are pooled on are
  // on_input (input pixels, not clipped).
  exporting::ImagePrediction run(const exporting::NetworkInput& in, const nn::NmsOptions& nms);
  // The DDFP vector of a box of the last run. oracle-multi rounds the box
  // outward to whole pixels first, IN PLACE, as the reference does to the
  // boxes it later scores.
  std::vector<float> vector(PixelBox& box);
  int64_t dim() const;
  const FeatureOptions& options() const { return opt_; }

 private:
  exporting::Detector& model_;
  FeatureOptions opt_;
  oracle::Oracle* oracle_;
  Tensor x_;                   // last input
  std::vector<Tensor> maps_;   // contiguous (1, C, h, w) maps the kind pools
  Tensor crop_;                // reused oracle-multi crop buffer
};

}  // namespace auxft::personalize
