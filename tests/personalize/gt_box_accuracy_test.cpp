// --query-gt-boxes scoring (personalize/gt_box_accuracy.h) on hand-built
// vectors, and the report's gt-top1 column (only when computed).
#include <gtest/gtest.h>

#include "personalize/gt_box_accuracy.h"
#include "personalize/report.h"

namespace auxft::personalize {
namespace {

TEST(GtBoxAccuracy, TwoPrototypesThreeQueriesIsTwoThirds) {
  for (const char* name : {"conditional", "protonet-l2", "protonet-cos"}) {
    SCOPED_TRACE(name);
    auto learner = make_learner(name, false);
    learner->add({1, 0}, 0, 0);
    learner->add({0, 1}, 0, 1);
    GtBoxTally t;
    // Nearest prototype: 0, 1, 0; GT fine: 0, 1, 1 -> 2 of 3.
    tally_gt_boxes(*learner, {{0.9f, 0.1f}, {0.1f, 0.9f}}, {0, 0}, {0, 1}, t);
    tally_gt_boxes(*learner, {{0.8f, 0.2f}}, {0}, {1}, t);
    EXPECT_EQ(t.boxes, 3);
    EXPECT_EQ(t.correct, 2);
    EXPECT_NEAR(t.percent(), 66.67, 0.005);
  }
  GtBoxTally empty;
  EXPECT_DOUBLE_EQ(empty.percent(), 0.0);
}

TEST(GtBoxAccuracy, UnknownCoarseClassIsWrong) {
  auto learner = make_learner("conditional", false);
  learner->add({1, 0}, 0, 0);
  GtBoxTally t;
  tally_gt_boxes(*learner, {{1, 0}, {1, 0}}, {0, 7}, {0, 0}, t);  // coarse 7 has no prototype: kNoFine
  EXPECT_EQ(t.boxes, 2);
  EXPECT_EQ(t.correct, 1);
  EXPECT_THROW(tally_gt_boxes(*learner, {{1, 0}}, {0, 0}, {0}, t), std::invalid_argument);
}

TEST(GtBoxAccuracy, ReportHasTheColumnOnlyWhenComputed) {
  ReportRow r;
  r.features = "last";
  r.learner = "conditional";
  r.summary.episodes.resize(2);
  const std::string plain_table = format_table({r}, "t"), plain_csv = format_csv({r});
  EXPECT_EQ(plain_table.find("gt-top1"), std::string::npos);
  EXPECT_EQ(plain_csv.find("gt_top1"), std::string::npos);
  r.summary.query_gt_boxes = true;
  r.summary.gt_top1 = {66.666, 2.5};
  const std::string table = format_table({r}, "t"), csv = format_csv({r});
  EXPECT_NE(table.find("gt-top1 %"), std::string::npos) << table;
  EXPECT_NE(table.find("66.7 ± 2.5"), std::string::npos) << table;
  EXPECT_NE(csv.find("acc_mean,acc_std,gt_top1_mean,gt_top1_std,ms_query_mean"), std::string::npos) << csv;
  EXPECT_NE(csv.find(",66.6660,2.5000,"), std::string::npos) << csv;
}

}  // namespace
}  // namespace auxft::personalize
