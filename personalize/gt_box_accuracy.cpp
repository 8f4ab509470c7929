// Fine top-1 accuracy on GT query boxes (see gt_box_accuracy.h).
#include "personalize/gt_box_accuracy.h"

#include <stdexcept>

namespace auxft::personalize {

void tally_gt_boxes(const FewShotLearner& learner, const std::vector<std::vector<float>>& vectors,
                    const std::vector<int>& coarse, const std::vector<int>& fine, GtBoxTally& tally) {
  if (vectors.size() != coarse.size() || vectors.size() != fine.size())
    throw std::invalid_argument("tally_gt_boxes: vectors, coarse and fine differ in length");
  for (size_t i = 0; i < vectors.size(); ++i) {
    ++tally.boxes;
    if (learner.classify(vectors[i], coarse[i]) == fine[i]) ++tally.correct;
  }
}

}  // namespace auxft::personalize
