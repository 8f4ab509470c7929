// match_by_iou on a hand-made IoU matrix: an IoU tie between two labels for
// one detection, one label wanted by three detections, and an IoU exactly at
// the threshold.
#include <gtest/gtest.h>

#include <utility>
#include <vector>

#include "train/iou_match.h"

namespace auxft::train {
namespace {

// [labels x dets], threshold 0.5. Sorted candidates (stable, IoU-descending):
// (L0,d2,.8) (L0,d0,.7) (L1,d0,.7) (L0,d1,.6) (L1,d3,.5). Each detection's
// best label: d2->L0, d0->L0 (the tie goes to the lower label), d1->L0,
// d3->L1 (only with IoU >= 0.5). So L1 loses d0 to L0.
const std::vector<double> kIou = {0.7, 0.6, 0.8, 0.0,   // L0
                                  0.7, 0.0, 0.0, 0.5};  // L1

std::vector<std::pair<size_t, size_t>> label_det_pairs(IouCut cut, LabelPick pick) {
  std::vector<std::pair<size_t, size_t>> out;
  for (const IouMatch& m : match_by_iou(kIou, 2, 4, 0.5, cut, pick)) out.emplace_back(m.label, m.det);
  return out;
}

using Pairs = std::vector<std::pair<size_t, size_t>>;

TEST(IouMatch, label_keeps_its_lowest_index_detection_for_metrics) {
  EXPECT_EQ(label_det_pairs(IouCut::kAtLeast, LabelPick::kLowestDetection), (Pairs{{0, 0}, {1, 3}}));
}

TEST(IouMatch, label_keeps_its_best_iou_detection_for_the_confusion_matrix) {
  EXPECT_EQ(label_det_pairs(IouCut::kAtLeast, LabelPick::kBestIou), (Pairs{{0, 2}, {1, 3}}));
}

TEST(IouMatch, iou_equal_to_the_threshold_counts_only_with_at_least) {
  EXPECT_EQ(label_det_pairs(IouCut::kAbove, LabelPick::kLowestDetection), (Pairs{{0, 0}}));
  EXPECT_EQ(label_det_pairs(IouCut::kAbove, LabelPick::kBestIou), (Pairs{{0, 2}}));
}

TEST(IouMatch, matches_carry_their_iou_and_nothing_matches_without_labels) {
  const auto m = match_by_iou(kIou, 2, 4, 0.5, IouCut::kAtLeast, LabelPick::kBestIou);
  ASSERT_EQ(m.size(), 2u);
  EXPECT_EQ(m[0].iou, 0.8);
  EXPECT_EQ(m[1].iou, 0.5);
  EXPECT_TRUE(match_by_iou({}, 0, 4, 0.5, IouCut::kAtLeast, LabelPick::kBestIou).empty());
}

}  // namespace
}  // namespace auxft::train
