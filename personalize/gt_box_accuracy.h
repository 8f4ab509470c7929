// --query-gt-boxes: fine top-1 accuracy on the query images' ground-truth
// boxes, independent of detection quality (issue 11 item 4). Each GT box's
// vector (pooled as the support's GT boxes are) is classified by the
// episode's learner with the GT coarse class; a box is correct when the
// learner returns its GT fine class (kNoFine counts as wrong).
//   accuracy = 100 * correct / GT query boxes (0 when there are none).
#pragma once

#include <cstdint>
#include <vector>

#include "personalize/fewshot.h"

namespace auxft::personalize {

struct GtBoxTally {
  int64_t correct = 0, boxes = 0;
  double percent() const { return boxes ? 100.0 * static_cast<double>(correct) / static_cast<double>(boxes) : 0.0; }
};

// Adds one query image's GT boxes: vectors[i] with GT coarse[i] and fine[i].
void tally_gt_boxes(const FewShotLearner& learner, const std::vector<std::vector<float>>& vectors,
                    const std::vector<int>& coarse, const std::vector<int>& fine, GtBoxTally& tally);

}  // namespace auxft::personalize
