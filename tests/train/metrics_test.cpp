// mAP code: hand-made cases with AP worked out by hand, and ap_per_class vs
// a numpy implementation of ultralytics' (tests/train/ref/ap_ref.py).
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>

#include "core/npy.h"
#include "tests/support/reference.h"
#include "train/metrics.h"

namespace auxft::train {
namespace {

Label L(int64_t c, double x1, double y1, double x2, double y2) { return {{x1, y1, x2, y2}, c}; }
Prediction P(int64_t c, double conf, double x1, double y1, double x2, double y2) { return {{x1, y1, x2, y2}, conf, c}; }

// Trapezoid over 101 points of an envelope that is 1 up to recall 1 and 0 at
// x = 1 exactly: 99 full intervals plus half of the last = 0.995.
constexpr double kPerfectAp = 0.995;

TEST(Metrics, perfect_detections) {
  DetectionMetrics m;
  m.add_image({P(0, 0.9, 0, 0, 10, 10), P(0, 0.8, 20, 20, 30, 30)}, {L(0, 0, 0, 10, 10), L(0, 20, 20, 30, 30)});
  ApResult r = m.compute();
  EXPECT_NEAR(r.map50, kPerfectAp, 1e-12);
  EXPECT_NEAR(r.map50_95, kPerfectAp, 1e-12);
}

TEST(Metrics, half_missed) {
  // One of two labels found: recall 0.5 at precision 1. Envelope 1 on [0, 0.5],
  // then linear to 0 at 1: 0.5 + 0.25 = 0.75 (exact under the trapezoid rule).
  DetectionMetrics m;
  m.add_image({P(0, 0.9, 0, 0, 10, 10)}, {L(0, 0, 0, 10, 10), L(0, 20, 20, 30, 30)});
  EXPECT_NEAR(m.compute().map50, 0.75, 1e-12);
}

TEST(Metrics, wrong_class_scores_zero) {
  DetectionMetrics m;
  m.add_image({P(1, 0.9, 0, 0, 10, 10)}, {L(0, 0, 0, 10, 10)});
  ApResult r = m.compute();
  ASSERT_EQ(r.classes, (std::vector<int64_t>{0}));  // class 1 has no labels: ignored
  EXPECT_EQ(r.map50, 0.0);
}

TEST(Metrics, duplicate_detection_is_a_false_positive) {
  // TP then FP at recall 1: precision 1 then 0.5; the envelope is 1 up to recall 1.
  DetectionMetrics m;
  m.add_image({P(0, 0.9, 0, 0, 10, 10), P(0, 0.8, 0, 0, 10, 10)}, {L(0, 0, 0, 10, 10)});
  auto tp = match_predictions({P(0, 0.9, 0, 0, 10, 10), P(0, 0.8, 0, 0, 10, 10)}, {L(0, 0, 0, 10, 10)});
  EXPECT_TRUE(tp[0][0]);
  EXPECT_FALSE(tp[1][0]);
  EXPECT_NEAR(m.compute().map50, kPerfectAp, 1e-12);
}

TEST(Metrics, iou_thresholds_split_map50_95) {
  // IoU 0.72 (box shifted): TP at 0.50 ... 0.70 (5 of 10 thresholds).
  const double iou = box_iou({0, 0, 100, 100}, {0, 0, 100, 72});
  ASSERT_NEAR(iou, 0.72, 1e-9);
  DetectionMetrics m;
  m.add_image({P(0, 0.9, 0, 0, 100, 72)}, {L(0, 0, 0, 100, 100)});
  ApResult r = m.compute();
  EXPECT_NEAR(r.map50, kPerfectAp, 1e-12);
  EXPECT_NEAR(r.map50_95, 0.5 * kPerfectAp, 1e-12);
}

TEST(Metrics, label_keeps_lowest_index_detection_not_best_iou) {
  // Both detections' best label is the same; the first (higher score) wins even with lower IoU.
  auto tp = match_predictions({P(0, 0.9, 0, 0, 100, 80), P(0, 0.8, 0, 0, 100, 100)}, {L(0, 0, 0, 100, 100)});
  EXPECT_TRUE(tp[0][0]);
  EXPECT_FALSE(tp[1][0]);
}

TEST(Metrics, ap_per_class_matches_numpy_reference) {
  const std::string d = testing::reference_dir("tests/train/ref/ap_ref.py");
  Tensor tp_t = load_npy(d + "/tp.npy");
  std::vector<double> conf = load_npy(d + "/conf.npy").to_vector();
  std::vector<int64_t> pc, tc;
  for (double v : load_npy(d + "/pred_cls.npy").to_vector()) pc.push_back(static_cast<int64_t>(v));
  for (double v : load_npy(d + "/target_cls.npy").to_vector()) tc.push_back(static_cast<int64_t>(v));
  std::vector<std::array<bool, kIouThresholds>> tp(conf.size());
  for (size_t i = 0; i < conf.size(); ++i)
    for (int t = 0; t < kIouThresholds; ++t) tp[i][t] = tp_t.at({static_cast<int64_t>(i), t}) > 0.5;
  ApResult r = ap_per_class(tp, conf, pc, tc);
  Tensor ap = load_npy(d + "/ap.npy");
  std::vector<double> p = load_npy(d + "/p.npy").to_vector(), rr = load_npy(d + "/r.npy").to_vector();
  ASSERT_EQ(static_cast<int64_t>(r.classes.size()), ap.size(0));
  for (size_t c = 0; c < r.classes.size(); ++c) {
    for (int t = 0; t < kIouThresholds; ++t) EXPECT_NEAR(r.ap[c][t], ap.at({static_cast<int64_t>(c), t}), 1e-12);
    EXPECT_NEAR(r.precision[c], p[c], 1e-12);
    EXPECT_NEAR(r.recall[c], rr[c], 1e-12);
  }
}

}  // namespace
}  // namespace auxft::train
