// The non-episodic coarse upper limit (personalize/upper_limit.h) on
// hand-made detections: GT fine ids are scored as their idmap coarse ids,
// boxes are un-letterboxed and clipped before matching (the clip changes how
// many IoU thresholds a box passes), accuracy is per image, and a fine id
// without an idmap entry is an error naming the meta file.
#include "personalize/upper_limit.h"

#include <gtest/gtest.h>

namespace auxft::personalize {
namespace {

// A 100 x 50 image on a 100 canvas: no scaling, 25 px of padding on top.
data::Letterbox wide_letterbox() {
  data::Letterbox lb;
  lb.orig_w = 100, lb.orig_h = 50, lb.resized_w = 100, lb.resized_h = 50;
  lb.left = 0, lb.top = 25, lb.pad_x = 0, lb.pad_y = 25, lb.size = 100;
  return lb;
}

// GT fine ids with canvas boxes, and coarse detections (canvas pixels).
ImageFeatures image(std::vector<int> fine, std::vector<PixelBox> gt, std::vector<nn::Detection> dets) {
  ImageFeatures f;
  f.lb = wide_letterbox();
  f.gt_fine = std::move(fine);
  f.gt_canvas = std::move(gt);
  f.dets = std::move(dets);
  return f;
}

// fine 0, 1 -> coarse 2; fine 2 -> coarse 7.
const std::vector<int> kIdmap{2, 2, 7};

TEST(UpperLimit, ScoresTheDetectorsCoarseClassAgainstIdmapOfTheFineGt) {
  EpisodeMetrics m;
  // Original (10, 10)-(50, 50) is canvas (10, 35)-(50, 75).
  add_upper_limit_image(image({1}, {{10, 35, 50, 75}}, {{10, 35, 50, 75, 0.9f, 2}}), kIdmap, "meta.yaml", m);
  add_upper_limit_image(image({2}, {{60, 30, 90, 70}}, {{60, 30, 90, 70, 0.8f, 7}}), kIdmap, "meta.yaml", m);
  EXPECT_NEAR(m.compute().map50_95, 99.5, 1e-9);  // every coarse class found exactly
  EXPECT_NEAR(m.compute().map50, 99.5, 1e-9);
  EXPECT_DOUBLE_EQ(m.accuracy(), 100.0);
  // The fine ids themselves (1, 2) would match nothing: detections of class 1 and 2 score 0.
  EpisodeMetrics fine;
  add_upper_limit_image(image({1}, {{10, 35, 50, 75}}, {{10, 35, 50, 75, 0.9f, 1}}), kIdmap, "meta.yaml", fine);
  EXPECT_DOUBLE_EQ(fine.compute().map50_95, 0.0);
  EXPECT_DOUBLE_EQ(fine.accuracy(), 0.0);
}

TEST(UpperLimit, BoxesAreClippedToTheOriginalImageBeforeMatching) {
  // GT original (10, 0)-(50, 40) = canvas (10, 25)-(50, 65). Detection canvas y 17..62
  // -> original -8..37, clipped to 0..37: IoU 1480 / 1600 = 0.925, correct at 9 of the
  // 10 thresholds (0.5 .. 0.9): mAP50-95 = 0.9 * 99.5. Unclipped it would be
  // 1480 / 1920 = 0.771 (6 of 10).
  EpisodeMetrics m;
  add_upper_limit_image(image({0}, {{10, 25, 50, 65}}, {{10, 17, 50, 62, 0.9f, 2}}), kIdmap, "meta.yaml", m);
  EXPECT_NEAR(m.compute().map50_95, 99.5 * 9 / 10, 1e-6);
  EXPECT_NEAR(m.compute().map50, 99.5, 1e-9);
}

TEST(UpperLimit, AccuracyCountsImagesWithAnyRightCoarseClass) {
  EpisodeMetrics m;
  // Image 1: a right-class box far from the GT is still a retrieval hit; image 2: wrong class only.
  add_upper_limit_image(image({2}, {{10, 35, 50, 75}}, {{60, 30, 90, 70, 0.9f, 7}}), kIdmap, "meta.yaml", m);
  add_upper_limit_image(image({0}, {{10, 35, 50, 75}}, {{10, 35, 50, 75, 0.8f, 7}}), kIdmap, "meta.yaml", m);
  add_upper_limit_image(image({0}, {{10, 35, 50, 75}}, {}), kIdmap, "meta.yaml", m);  // no detection
  EXPECT_NEAR(m.accuracy(), 100.0 / 3.0, 1e-12);
  EXPECT_DOUBLE_EQ(m.compute().map50_95, 0.0);  // nothing correct at any threshold
}

TEST(UpperLimit, FineIdWithoutIdmapEntryNamesTheMetaFile) {
  EpisodeMetrics m;
  try {
    add_upper_limit_image(image({3}, {{10, 35, 50, 75}}, {}), kIdmap, "/data/pod/data.yaml", m);
    ADD_FAILURE() << "accepted fine id 3";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("fine class 3 has no idmap entry in /data/pod/data.yaml"), std::string::npos)
        << e.what();
  }
}

}  // namespace
}  // namespace auxft::personalize
