// YOLOv8's detection loss, as ultralytics v8DetectionLoss (spec yolov8.md §4):
// TaskAlignedAssigner targets, BCE class loss over target_scores_sum, CIoU box
// loss and DFL loss weighted by the target scores, gains box 7.5 / cls 0.5 /
// dfl 1.5. Differentiable through the engine with respect to the raw head maps.
#pragma once

#include <array>
#include <vector>

#include "core/tensor.h"
#include "train/assigner.h"

namespace auxft::train {

// One ground-truth box of a batch, normalised to [0, 1] of the network input.
struct TargetBox {
  int64_t batch_index = 0;
  int64_t cls = 0;
  double cx = 0, cy = 0, w = 0, h = 0;
};

struct DetectionLossConfig {
  int64_t nc = 80;
  int64_t reg_max = 16;
  std::vector<int64_t> strides{8, 16, 32};
  double box_gain = 7.5, cls_gain = 0.5, dfl_gain = 1.5;
  AssignerConfig assigner;
};

struct DetectionLossResult {
  // B * (box + cls + dfl) with the gains applied: the tensor to back-propagate.
  Tensor total;
  // The logged loss items (gains applied, not multiplied by B).
  double box = 0, cls = 0, dfl = 0;
  int64_t num_foreground = 0;
  // The sum of the target scores; all three losses are divided by max(it, 1)
  // (data-parallel training divides by the sum over the ranks instead).
  double target_score_sum = 0;
};

// maps: the Detect head's train-mode outputs, one [B, 4*reg_max + nc, H_l, W_l]
// per stride. Throws naming the target on a class id outside [0, nc) or a
// batch index outside [0, B).
DetectionLossResult detection_loss(const std::vector<Tensor>& maps, const std::vector<TargetBox>& targets,
                                   const DetectionLossConfig& cfg);

}  // namespace auxft::train
