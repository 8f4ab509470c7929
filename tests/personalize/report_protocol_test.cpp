// The protocol parts of the report (personalize/report.h): the model column,
// the upper-limit row, Table I's "rel." rows (100 x auxft / last and / oracle-single
// for the same learner and shots) and the --table-csv format, on rows with
// hand-set numbers.
#include "personalize/report.h"

#include <gtest/gtest.h>

#include <cmath>

namespace auxft::personalize {
namespace {

ReportRow row(const std::string& features, const std::string& model, int shots, double map, double map50, double acc,
              std::optional<double> gt = std::nullopt, const std::string& learner = "conditional") {
  ReportRow r;
  r.features = features;
  r.model = model;
  r.learner = learner;
  r.shots = shots;
  r.dim = 384;
  r.summary.episodes.resize(3);
  r.summary.map50_95 = {map, 1.0};
  r.summary.map50 = {map50, 2.0};
  r.summary.accuracy = {acc, 3.0};
  if (gt) {
    r.summary.query_gt_boxes = true;
    r.summary.gt_top1 = {*gt, 0.5};
  }
  return r;
}

ReportRow upper(double map, double map50, double acc) {
  ReportRow r = row(kUpperLimitRow, "base", 0, map, map50, acc);
  r.summary.episodes.resize(1);
  r.summary.map50_95.std = r.summary.map50.std = r.summary.accuracy.std = 0;
  return r;
}

TEST(ReportProtocol, RelativeRowsAreAuxftOverBaselineAndOracleForTheSameShots) {
  const std::vector<ReportRow> rows{
      row("last", "base", 1, 38.5, 50, 40, 20.0),   row("last", "base", 5, 40, 60, 80),
      row("auxft", "distilled", 1, 48.8, 75, 50, 30.0), row("auxft", "distilled", 5, 20, 30, 40),
      row("oracle-single", "base", 1, 61.9, 100, 0),    upper(70, 80, 90)};
  const auto rel = relative_rows(rows);
  ASSERT_EQ(rel.size(), 3u);  // baseline at 1 and 5 shots, oracle at 1 shot only
  EXPECT_EQ(rel[0].against, "last");
  EXPECT_EQ(rel[0].shots, 1);
  EXPECT_NEAR(rel[0].map50_95, 100.0 * 48.8 / 38.5, 1e-9);  // Table I: 126.8 %
  EXPECT_NEAR(rel[0].map50, 150.0, 1e-9);
  EXPECT_NEAR(rel[0].accuracy, 125.0, 1e-9);
  ASSERT_TRUE(rel[0].gt_top1.has_value());
  EXPECT_NEAR(*rel[0].gt_top1, 150.0, 1e-9);
  EXPECT_EQ(rel[1].against, "last");
  EXPECT_EQ(rel[1].shots, 5);
  EXPECT_NEAR(rel[1].map50_95, 50.0, 1e-9);
  EXPECT_NEAR(rel[1].accuracy, 50.0, 1e-9);
  EXPECT_FALSE(rel[1].gt_top1.has_value());  // neither 5-shot row computed it
  EXPECT_EQ(rel[2].against, "oracle-single");
  EXPECT_NEAR(rel[2].map50_95, 100.0 * 48.8 / 61.9, 1e-9);  // Table I: 78.8 %
  EXPECT_NEAR(rel[2].map50, 75.0, 1e-9);
  EXPECT_TRUE(std::isnan(rel[2].accuracy));  // the oracle's 0: no ratio
  EXPECT_FALSE(rel[2].gt_top1.has_value());  // the oracle row has no gt-top1
  const std::string text = format_relative(rel);
  EXPECT_NE(text.find("rel. baseline (last)"), std::string::npos) << text;
  EXPECT_NE(text.find("mAP50-95 126.8%"), std::string::npos) << text;
  EXPECT_NE(text.find("gt-top1 150.0%"), std::string::npos) << text;
  EXPECT_NE(text.find("rel. oracle (oracle-single)"), std::string::npos) << text;
  EXPECT_NE(text.find("mAP50-95 78.8%"), std::string::npos) << text;
  EXPECT_NE(text.find("acc -"), std::string::npos) << text;
  // Other learners do not pair; nothing to print without the pair.
  EXPECT_TRUE(relative_rows({row("auxft", "distilled", 1, 1, 1, 1), row("last", "base", 1, 1, 1, 1, {}, "simpleshot")})
                  .empty());
  EXPECT_EQ(format_relative({}), "");
}

TEST(ReportProtocol, TableCsvHasOneLinePerRowAndShotsWithTheUpperLimitPerShots) {
  const std::vector<ReportRow> rows{row("last", "base", 1, 38.5, 50.25, 40, 20.125),
                                    row("last", "base", 5, 40, 60, 80),
                                    row("auxft", "distilled", 1, 48.8, 75, 50, 30.0),
                                    row("auxft", "distilled", 5, 20, 30, 40.123456),
                                    upper(70, 80.5, 90)};
  EXPECT_EQ(format_table_csv(rows, 7),
            "row,model,seed,shots,gt_acc,acc,map50_95,map50\n"
            "last,base,7,1,20.1250,40.0000,38.5000,50.2500\n"
            "last,base,7,5,,80.0000,40.0000,60.0000\n"
            "auxft,distilled,7,1,30.0000,50.0000,48.8000,75.0000\n"
            "auxft,distilled,7,5,,40.1235,20.0000,30.0000\n"
            "upper-limit,base,7,1,,90.0000,70.0000,80.5000\n"
            "upper-limit,base,7,5,,90.0000,70.0000,80.5000\n");
  // Two learners would give two lines for (last, 1): refused.
  try {
    format_table_csv({row("last", "base", 1, 1, 1, 1), row("last", "base", 1, 1, 1, 1, {}, "simpleshot")}, 0);
    ADD_FAILURE() << "accepted two rows for (last, 1)";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("two rows for features last at 1 shots"), std::string::npos) << e.what();
  }
}

TEST(ReportProtocol, TableAndCsvNameTheModelAndShowTheUpperLimitWithoutEpisodes) {
  std::vector<ReportRow> rows{row("last", "base", 1, 38.5, 50, 40), row("auxft", "distilled", 1, 48.8, 75, 50),
                              upper(70, 80, 90)};
  rows[1].r2_in = 0.987654321;
  rows[1].r2_heldout = 0.5;
  const std::string table = format_table(rows, "title");
  EXPECT_NE(table.find("features     model      learner"), std::string::npos) << table;
  EXPECT_NE(table.find("auxft        distilled  conditional"), std::string::npos) << table;
  EXPECT_NE(table.find("upper-limit  base       -            -      -       -    -         70.0"), std::string::npos)
      << table;
  const std::string csv = format_csv(rows);
  EXPECT_EQ(csv.substr(0, csv.find('\n')),
            "features,model,learner,shots,coarse,dim,episodes,map50_95_mean,map50_95_std,map50_mean,map50_std,acc_mean,"
            "acc_std,ms_query_mean,ms_query_std,ms_enroll_mean,ms_enroll_std,peak_mib,size_mb,r2_in,r2_heldout");
  EXPECT_NE(csv.find("\nlast,base,conditional,1,0,384,3,38.5000,1.0000,"), std::string::npos) << csv;
  EXPECT_NE(csv.find(",0.987654,0.500000\n"), std::string::npos) << csv;  // the auxft row
  EXPECT_NE(csv.find("\nupper-limit,base,,,,,1,70.0000,0.0000,80.0000,0.0000,90.0000,0.0000,"), std::string::npos)
      << csv;
  EXPECT_EQ(format_csv({rows[0]}).find("r2_in"), std::string::npos);  // only with --r2-concat
}

}  // namespace
}  // namespace auxft::personalize
