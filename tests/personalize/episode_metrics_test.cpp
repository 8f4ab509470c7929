// The episode metrics (the reference's Metrics, auxft.md §6.7-6.8) on
// hand-made predictions with hand-computed AP (ultralytics' 101-point
// trapezoid of the precision envelope; a perfect class scores 0.995).
// ultralytics' ap_per_class itself is checked against numpy in
// tests/train/metrics_test.cpp.
#include "personalize/episodic.h"

#include <gtest/gtest.h>

namespace auxft::personalize {
namespace {

using train::Label;
using train::Prediction;

const train::BoxXyxy kA{10, 10, 50, 50}, kB{100, 100, 160, 140}, kFar{300, 300, 340, 340};

TEST(EpisodeMetrics, Perfect) {
  EpisodeMetrics m;
  m.add_image({{kA, 0.9, 0}}, {{kA, 0}});
  m.add_image({{kB, 0.8, 1}}, {{kB, 1}});
  EXPECT_NEAR(m.compute().map50_95, 99.5, 1e-9);
  EXPECT_NEAR(m.compute().map50, 99.5, 1e-9);
  EXPECT_DOUBLE_EQ(m.accuracy(), 100.0);
}

TEST(EpisodeMetrics, HalfMissedClass) {
  // Class 0 found, class 1 never predicted: (0.995 + 0) / 2.
  EpisodeMetrics m;
  m.add_image({{kA, 0.9, 0}}, {{kA, 0}});
  m.add_image({}, {{kB, 1}});
  EXPECT_NEAR(m.compute().map50_95, 49.75, 1e-9);
  EXPECT_DOUBLE_EQ(m.accuracy(), 50.0);
}

TEST(EpisodeMetrics, HalfMissedInstances) {
  // One class, two GT, one found at precision 1: envelope 1 up to recall
  // 0.5, then the line to (1, 0): area 0.5 + 0.25.
  EpisodeMetrics m;
  m.add_image({{kA, 0.9, 0}}, {{kA, 0}});
  m.add_image({}, {{kB, 0}});
  EXPECT_NEAR(m.compute().map50_95, 75.0, 1e-9);
}

TEST(EpisodeMetrics, WrongClassScoresZero) {
  // Right place, wrong instance: nothing correct -> 0 (the reference's rule),
  // and no retrieval hit.
  EpisodeMetrics m;
  m.add_image({{kA, 0.9, 1}}, {{kA, 0}});
  EXPECT_DOUBLE_EQ(m.compute().map50_95, 0.0);
  EXPECT_DOUBLE_EQ(m.accuracy(), 0.0);
}

TEST(EpisodeMetrics, DuplicateAfterTheTruePositiveCostsNothing) {
  // TP at 0.9, its duplicate at 0.8 is a FP after recall already reached 1.
  EpisodeMetrics m;
  m.add_image({{kA, 0.9, 0}, {kA, 0.8, 0}}, {{kA, 0}});
  EXPECT_NEAR(m.compute().map50_95, 99.5, 1e-9);
}

TEST(EpisodeMetrics, FalsePositiveRankedFirstHalvesAP) {
  // FP at 0.9 then TP at 0.8: points (recall, precision) (0, 0), (1, 0.5);
  // envelope over [0, 0, 1, 1] x [1, 0.5, 0.5, 0]. np.interp takes the last
  // of the repeated x = 0 points (0.5) and gives 0 at x = 1:
  // 0.01 * (0.5 + 98 * 0.5 + 0.25) = 0.4975.
  EpisodeMetrics m;
  m.add_image({{kFar, 0.9, 0}, {kA, 0.8, 0}}, {{kA, 0}});
  EXPECT_NEAR(m.compute().map50_95, 49.75, 1e-9);
  EXPECT_DOUBLE_EQ(m.accuracy(), 100.0);  // any box of the right instance is a hit
}

TEST(EpisodeMetrics, IoUThresholdsAverage) {
  // Prediction IoU 0.825 with the GT (40x33 inside 40x40): correct at
  // 0.50..0.80 (7 thresholds of 10) -> mAP50-95 = 0.995 * 7 / 10.
  const train::BoxXyxy pred{10, 10, 50, 43};
  EpisodeMetrics m;
  m.add_image({{pred, 0.9, 0}}, {{kA, 0}});
  EXPECT_NEAR(m.compute().map50_95, 99.5 * 7 / 10, 1e-6);
  EXPECT_NEAR(m.compute().map50, 99.5, 1e-9);
}

TEST(EpisodeMetrics, MeanStdIsPopulation) {
  const MeanStd r = mean_std({1, 2, 3, 4});
  EXPECT_DOUBLE_EQ(r.mean, 2.5);
  EXPECT_DOUBLE_EQ(r.std, std::sqrt(1.25));
}

}  // namespace
}  // namespace auxft::personalize
