// Detection metrics as ultralytics computes them (spec yolov8.md §9):
// per-image matching of predictions to labels at IoU thresholds
// 0.50:0.05:0.95, then ap_per_class with the 101-point trapezoid AP,
// mAP50, mAP50-95, and P / R at the maximum of the smoothed mean F1.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

namespace auxft::train {

constexpr int kIouThresholds = 10;
// linspace(0.5, 0.95, 10) as float32 values (the comparison is IoU >= tau).
const std::array<float, kIouThresholds>& iou_thresholds();

struct BoxXyxy {
  double x1 = 0, y1 = 0, x2 = 0, y2 = 0;
};

struct Prediction {
  BoxXyxy box;
  double conf = 0;
  int64_t cls = 0;
};

struct Label {
  BoxXyxy box;
  int64_t cls = 0;
};

// IoU with eps 1e-7 in the denominator (box_iou).
double box_iou(const BoxXyxy& a, const BoxXyxy& b);

// TP flags [detections][10] for one image (match_predictions): each detection
// takes its best label; each label keeps its lowest-index detection.
// Detections are expected in descending score order (NMS output).
std::vector<std::array<bool, kIouThresholds>> match_predictions(const std::vector<Prediction>& preds,
                                                                 const std::vector<Label>& labels);

struct ApResult {
  std::vector<int64_t> classes;                        // unique target classes, ascending
  std::vector<std::array<double, kIouThresholds>> ap;  // per class
  std::vector<double> precision, recall, f1;           // per class at the best-F1 confidence
  double mp = 0, mr = 0;                               // mean P, R
  double map50 = 0, map75 = 0, map50_95 = 0;
  // The plots' curves (ultralytics ap_per_class(plot=True)), per class on the
  // kCurvePoints grid px = linspace(0, 1, 1000): P, R and F1 over confidence
  // px, and the PR curve (the precision envelope at recall px, IoU 0.5).
  // A class without predictions has all-zero curves.
  std::vector<std::vector<double>> p_curve, r_curve, f1_curve, pr_curve;
  std::vector<int64_t> instances;                      // labels per class
};

constexpr int kCurvePoints = 1000;
// px[g] = g / 999, the curves' grid.
double curve_x(int g);

// Accumulates per-image statistics over a data set, then scores them.
class DetectionMetrics {
 public:
  void add_image(const std::vector<Prediction>& preds, const std::vector<Label>& labels);
  ApResult compute() const;
  int64_t num_images() const { return images_; }

 private:
  std::vector<std::array<bool, kIouThresholds>> tp_;
  std::vector<double> conf_;
  std::vector<int64_t> pred_cls_, target_cls_;
  int64_t images_ = 0;
};

// ap_per_class on accumulated statistics.
ApResult ap_per_class(const std::vector<std::array<bool, kIouThresholds>>& tp, const std::vector<double>& conf,
                      const std::vector<int64_t>& pred_cls, const std::vector<int64_t>& target_cls);

// compute_ap: recall/precision curve -> AP (101-point trapezoid on the envelope).
// pr_curve (when given): the envelope interpolated at the kCurvePoints recalls.
double compute_ap(const std::vector<double>& recall, const std::vector<double>& precision,
                  std::vector<double>* pr_curve = nullptr);

// ultralytics' smooth(y, f): a box filter of round(n f 2) / 2 * 2 + 1 taps,
// the ends padded with the end values (f 0.1: the P/R pick, 0.05: the plots).
std::vector<double> smooth_box(const std::vector<double>& y, double fraction);

}  // namespace auxft::train
