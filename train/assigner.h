// TaskAlignedAssigner (ultralytics 8.0.x; spec yolov8.md §4.2): picks, for
// each ground-truth box, the anchors whose predictions align best with it
// (t = score^alpha * CIoU^beta), resolves anchors claimed by several boxes by
// highest CIoU, and builds normalised soft class targets. No gradient.
//
// Shapes (one image; A anchors, M padded gt rows, nc classes), all in pixels:
//   scores [A, nc] (sigmoid probabilities), pred_boxes [A, 4] xyxy,
//   anchors [A, 2] (x, y), gt_labels [M], gt_boxes [M, 4] xyxy, gt_valid [M].
#pragma once

#include <cstdint>
#include <vector>

namespace auxft::train {

struct AssignerConfig {
  int topk = 10;
  double alpha = 0.5;
  double beta = 6.0;
  double eps = 1e-9;
};

template <typename T>
struct Assignment {
  std::vector<int64_t> target_labels;  // [A]
  std::vector<T> target_boxes;         // [A, 4] xyxy pixels (gt 0's box for background)
  std::vector<T> target_scores;        // [A, nc]
  std::vector<uint8_t> fg_mask;        // [A]
  std::vector<int64_t> target_gt_idx;  // [A]
};

template <typename T>
Assignment<T> assign_task_aligned(const T* scores, const T* pred_boxes, const T* anchors, int64_t A, int64_t nc,
                                  const std::vector<int64_t>& gt_labels, const std::vector<T>& gt_boxes,
                                  const std::vector<uint8_t>& gt_valid, const AssignerConfig& cfg = {});

}  // namespace auxft::train
