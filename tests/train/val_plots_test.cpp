// issue 14 item 2: the validation pictures and what they show. The confusion
// matrix against hand-counted matches, the P / R / F1 / PR curves at points
// worked out by hand, the smoothing filters against their closed forms, label
// placement in the mosaics, and every picture: its size and that it is not
// blank (pixel variance, ink inside the plotting area).
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <cmath>
#include <filesystem>

#include "core/random.h"
#include "tests/support/temp_dirs.h"
#include "train/confusion_matrix.h"
#include "train/metrics.h"
#include "train/plot.h"
#include "train/plot_batches.h"
#include "train/plot_canvas.h"
#include "train/plot_confusion.h"
#include "train/plot_curves.h"
#include "train/plot_labels.h"
#include "train/val_report.h"
#include "train/validator.h"

namespace auxft::train {
namespace {

namespace fs = std::filesystem;

Label L(int64_t c, double x1, double y1, double x2, double y2) { return {{x1, y1, x2, y2}, c}; }
Prediction P(int64_t c, double conf, double x1, double y1, double x2, double y2) { return {{x1, y1, x2, y2}, conf, c}; }

// Reads an image back and checks its size and that it holds a picture: the
// pixels vary, and the region (the plotting area) has non-white pixels.
void expect_picture(const fs::path& path, int width, int height, cv::Rect region = {}) {
  ASSERT_TRUE(fs::exists(path)) << path;
  const cv::Mat img = cv::imread(path.string(), cv::IMREAD_COLOR);
  ASSERT_FALSE(img.empty()) << path;
  if (width > 0) EXPECT_EQ(img.cols, width) << path;
  if (height > 0) EXPECT_EQ(img.rows, height) << path;
  cv::Scalar mean, stddev;
  cv::meanStdDev(img, mean, stddev);
  EXPECT_GT(stddev[0] + stddev[1] + stddev[2], 1.0) << path << ": blank";
  if (region.area() == 0) region = cv::Rect(0, 0, img.cols, img.rows);
  cv::Mat gray;
  cv::cvtColor(img(region & cv::Rect(0, 0, img.cols, img.rows)), gray, cv::COLOR_BGR2GRAY);
  EXPECT_GT(cv::countNonZero(gray < 200), 50) << path << ": nothing drawn in the plotting area";
}

TEST(ConfusionMatrix, counts_equal_the_hand_matched_boxes) {
  ConfusionMatrix m(2);
  // Image 1: label A (class 0) found as class 0 (TP); label B (class 1) found as
  // class 0 (confusion); a class-1 detection on nothing (FP background); a
  // detection below conf 0.25 ignored; label C (class 1) missed (FN background).
  m.add_image({P(0, 0.9, 0, 0, 10, 10), P(0, 0.8, 20, 20, 30, 30), P(1, 0.7, 50, 50, 60, 60), P(1, 0.2, 70, 70, 80, 80)},
              {L(0, 0, 0, 10, 10), L(1, 20, 20, 30, 31), L(1, 70, 70, 80, 80)});
  // Image 2: two detections on one label: the higher IoU one matches, the other is background.
  m.add_image({P(1, 0.9, 0, 0, 10, 12), P(1, 0.8, 0, 0, 10, 10)}, {L(1, 0, 0, 10, 10)});
  // Image 3: nothing matched at all (IoU 0.33 < 0.45): a miss and a background detection.
  m.add_image({P(0, 0.9, 0, 0, 10, 10)}, {L(0, 0, 0, 10, 30)});
  // [pred][truth], index 2 = background
  const int64_t want[3][3] = {{1, 1, 1}, {0, 1, 2}, {1, 1, 0}};
  for (int p = 0; p < 3; ++p)
    for (int t = 0; t < 3; ++t) EXPECT_EQ(m.count(p, t), want[p][t]) << "pred " << p << " truth " << t;
  EXPECT_NEAR(m.normalized(0, 0), 1.0 / 2.0, 1e-9);  // class 0: 2 labels, 1 found
  EXPECT_NEAR(m.normalized(2, 1), 1.0 / 3.0, 1e-9);  // class 1: 3 labels, 1 missed
}

// One class, two labels; detections 0.9 (TP), 0.6 (FP), 0.3 (TP).
ApResult three_detections() {
  DetectionMetrics m;
  m.add_image({P(0, 0.9, 0, 0, 10, 10), P(0, 0.6, 50, 50, 60, 60), P(0, 0.3, 20, 20, 30, 30)},
              {L(0, 0, 0, 10, 10), L(0, 20, 20, 30, 30)});
  return m.compute();
}

TEST(ValCurves, precision_recall_f1_at_hand_computed_points) {
  const ApResult r = three_detections();
  ASSERT_EQ(r.p_curve.size(), 1u);
  // At confidence px: R and P interpolated linearly in -conf between the
  // detections' (conf, R, P): (0.9, 1/2, 1), (0.6, 1/2, 1/2), (0.3, 1, 2/3);
  // below 0.3 the last values, above 0.9 R = 0 and P = 1.
  struct Point { int g; double r, p; };
  const double px500 = 500.0 / 999, px800 = 800.0 / 999;
  const double f500 = (0.6 - px500) / 0.3, f800 = (0.9 - px800) / 0.3;
  const Point pts[] = {{0, 1.0, 2.0 / 3}, {100, 1.0, 2.0 / 3}, {999, 0.0, 1.0},
                       {500, 0.5 + 0.5 * f500, 0.5 + (2.0 / 3 - 0.5) * f500}, {800, 0.5, 1.0 - 0.5 * f800}};
  for (const Point& q : pts) {
    EXPECT_NEAR(r.r_curve[0][q.g], q.r, 1e-12) << "g " << q.g;
    EXPECT_NEAR(r.p_curve[0][q.g], q.p, 1e-12) << "g " << q.g;
    EXPECT_NEAR(r.f1_curve[0][q.g], 2 * q.p * q.r / (q.p + q.r + 1e-16), 1e-12) << "g " << q.g;
  }
  // PR curve: recall [0, .5, .5, 1, 1], precision [1, 1, .5, 2/3, 0], whose envelope
  // (max from the right) is [1, 1, 2/3, 2/3, 0]: 1 at recall 0.25, 2/3 at 0.75, 0 at 1.
  EXPECT_NEAR(r.pr_curve[0][250], 1.0, 1e-12);
  EXPECT_NEAR(r.pr_curve[0][749], 2.0 / 3, 1e-12);
  EXPECT_NEAR(r.pr_curve[0][999], 0.0, 1e-12);
  EXPECT_EQ(r.instances, std::vector<int64_t>{2});
}

TEST(ValCurves, smoothing_filters_match_their_closed_forms) {
  // ultralytics smooth(y, 0.05) on 1000 points: 51 taps, a unit impulse spreads to 1/51.
  std::vector<double> impulse(1000, 0.0);
  impulse[500] = 1.0;
  const std::vector<double> box = smooth_box(impulse, 0.05);
  EXPECT_NEAR(box[475], 1.0 / 51, 1e-15);
  EXPECT_NEAR(box[525], 1.0 / 51, 1e-15);
  EXPECT_EQ(box[474], 0.0);
  EXPECT_EQ(box[526], 0.0);
  // gaussian_filter1d(sigma 3): radius 12, weights exp(-k^2 / 18) normalised;
  // an impulse in the middle of 41 points gives the weights themselves.
  std::vector<double> y(41, 0.0);
  y[20] = 1.0;
  double sum = 0;
  for (int k = -12; k <= 12; ++k) sum += std::exp(-k * k / 18.0);
  const std::vector<double> g = gaussian_smooth(y, 3.0);
  EXPECT_NEAR(g[20], 1.0 / sum, 1e-15);
  EXPECT_NEAR(g[25], std::exp(-25 / 18.0) / sum, 1e-15);
  EXPECT_EQ(g[7], 0.0);
  // mode 'reflect' at the edge: [1, 0, 0, ...] sees itself mirrored: y[-1] = y[0].
  std::vector<double> e(30, 0.0);
  e[0] = 1.0;
  EXPECT_NEAR(gaussian_smooth(e, 3.0)[0], (1.0 + std::exp(-1 / 18.0)) / sum, 1e-15);
}

TEST(ValPlots, results_png_has_one_lr_panel_when_the_groups_agree) {
  const std::vector<std::string> cols{"epoch", "time", "train/box_loss", "lr/pg0", "lr/pg1", "lr/pg2"};
  std::vector<std::vector<double>> rows;
  for (int e = 1; e <= 12; ++e) rows.push_back({double(e), e * 1.5, 3.0 / e + 0.1 * (e % 3), 0.01 / e, 0.01 / e, 0.01 / e});
  const auto panels = results_panels(cols, rows);
  ASSERT_EQ(panels.size(), 2u);  // no time, one lr
  EXPECT_EQ(panels[1].title, "lr/pg0 = pg1 = pg2");
  rows[0][4] = 0.5;  // pg1 differs in warm-up: its own panel
  EXPECT_EQ(results_panels(cols, rows).size(), 3u);
  const fs::path dir = auxft::testing::process_temp_dir("val_plots_results");
  plot_results((dir / "results.png").string(), cols, rows);
  expect_picture(dir / "results.png", 3 * 360, 270, {60, 40, 280, 180});
  // One epoch only (a 1-epoch run): still a picture, no crash on a flat range.
  plot_results((dir / "one.png").string(), cols, {rows[0]});
  expect_picture(dir / "one.png", 3 * 360, 270);
}

TEST(ValPlots, curves_and_confusion_matrices_are_drawn) {
  const fs::path dir = auxft::testing::process_temp_dir("val_plots_curves");
  const ApResult r = three_detections();
  plot_curves(dir, r, {"circle"});
  for (const char* f : {"PR_curve.png", "F1_curve.png", "P_curve.png", "R_curve.png"})
    expect_picture(dir / f, 1200, 800, {100, 60, 700, 600});
  ConfusionMatrix m(3);
  m.add_image({P(0, 0.9, 0, 0, 10, 10), P(2, 0.9, 40, 40, 50, 50)}, {L(0, 0, 0, 10, 10), L(1, 20, 20, 30, 30)});
  plot_confusion_matrix(dir / "cm.png", m, {"circle", "square", "triangle"}, false);
  plot_confusion_matrix(dir / "cmn.png", m, {"circle", "square", "triangle"}, true);
  expect_picture(dir / "cm.png", 0, 0);
  expect_picture(dir / "cmn.png", 0, 0);
}

TEST(ValPlots, mosaic_labels_never_overlap_or_leave_their_tile) {
  LabelPlacer placer({0, 0, 100, 100});
  cv::Rect a, b, c;
  // Two boxes at the same spot: the second label goes elsewhere, not on the first.
  ASSERT_TRUE(placer.place({10, 30, 40, 40}, {30, 10}, a));
  ASSERT_TRUE(placer.place({10, 30, 40, 40}, {30, 10}, b));
  EXPECT_EQ((a & b).area(), 0);
  // A box at the right edge: its label is pulled inside the bounds.
  ASSERT_TRUE(placer.place({90, 60, 10, 20}, {40, 10}, c));
  EXPECT_LE(c.x + c.width, 100);
  EXPECT_EQ((c & a).area() + (c & b).area(), 0);
  // No room at all: refused rather than drawn over the others.
  LabelPlacer tiny({0, 0, 30, 10});
  cv::Rect d;
  ASSERT_TRUE(tiny.place({0, 0, 30, 10}, {30, 10}, d));
  EXPECT_FALSE(tiny.place({0, 0, 30, 10}, {30, 10}, d));
}

TEST(ValPlots, batch_mosaics_and_labels_jpg_are_drawn) {
  const fs::path dir = auxft::testing::process_temp_dir("val_plots_mosaic");
  Generator gen(3);
  TrainBatch b;
  b.images = Tensor::rand({5, 3, 64, 64}, gen);
  for (int i = 0; i < 5; ++i) {
    b.targets.push_back({i, i % 3, 0.5, 0.5, 0.6, 0.4});
    b.targets.push_back({i, 1, 0.9, 0.2, 0.2, 0.2});  // at the right edge
    b.paths.push_back("/data/images/img" + std::to_string(i) + ".jpg");
  }
  save_train_batch(dir.string(), 0, b, {"circle", "square", "triangle"});
  // 5 images: a 3 x 3 grid of 320-pixel tiles (64 scaled up 5x), 2 rows used.
  expect_picture(dir / "train_batch0.jpg", 960, 640);
  std::vector<data::Box> boxes;
  for (int i = 0; i < 200; ++i)
    boxes.push_back({i % 3, float(gen.uniform(0.1, 0.9)), float(gen.uniform(0.1, 0.9)), float(gen.uniform(0.05, 0.5)),
                     float(gen.uniform(0.05, 0.5))});
  plot_labels((dir / "labels.jpg").string(), boxes, {"circle", "square", "triangle"});
  expect_picture(dir / "labels.jpg", 1200, 1200, {600, 600, 600, 600});
  const std::vector<int64_t> h = histogram_2d({0.0, 0.99, 1.0, 0.5}, {0.0, 0.0, 1.0, 0.51}, 2);
  EXPECT_EQ(h, (std::vector<int64_t>{1, 1, 0, 2}));  // [row b][col a]: (0,0) (0.99,0) | (1,1) (0.5,0.51)
}

TEST(ValPlots, validator_writes_every_validation_picture) {
  const fs::path dir = auxft::testing::process_temp_dir("val_plots_validator");
  ValidatorOptions vo;
  vo.names = {"circle", "square"};
  vo.plots = true;
  Validator v(vo);
  Generator gen(5);
  TrainBatch b;
  b.images = Tensor::rand({2, 3, 64, 64}, gen);
  b.targets = {{0, 0, 0.25, 0.25, 0.25, 0.25}, {1, 1, 0.5, 0.5, 0.5, 0.5}};
  b.paths = {"a.png", "b.png"};
  std::vector<std::vector<nn::Detection>> dets{{{8, 8, 24, 24, 0.9f, 0}}, {{16, 16, 48, 48, 0.8f, 0}}};
  v.add_detections(dets, b);
  EXPECT_EQ(v.confusion().count(0, 0), 1);
  EXPECT_EQ(v.confusion().count(0, 1), 1);  // the square labelled, a circle predicted
  EXPECT_EQ(v.images_with_class(1), 1);
  const ApResult r = v.compute();
  v.save_plots(dir, r);
  for (const char* f : {"PR_curve.png", "F1_curve.png", "P_curve.png", "R_curve.png", "confusion_matrix.png",
                        "confusion_matrix_normalized.png", "val_batch0_labels.jpg", "val_batch0_pred.jpg"})
    expect_picture(dir / f, 0, 0);
  const auto rows = val_rows(r, v);
  ASSERT_EQ(rows.size(), 3u);
  EXPECT_EQ(rows[0].instances, 2);
  EXPECT_EQ(rows[2].name, "square");
  EXPECT_DOUBLE_EQ(rows[1].map50, r.ap[0][0]);
  write_val_metrics(dir, rows, {{"fitness", 0.5}});
  EXPECT_TRUE(fs::exists(dir / "metrics.json"));
  EXPECT_TRUE(fs::exists(dir / "metrics.csv"));
}

}  // namespace
}  // namespace auxft::train
