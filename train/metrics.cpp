#include "train/metrics.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include "train/iou_match.h"

namespace auxft::train {
namespace {

// numpy.interp: piecewise-linear through (xp, fp), xp ascending; clamped
// to fp's ends (or to left/right when given) outside.
double interp(double x, const std::vector<double>& xp, const std::vector<double>& fp, double left, double right) {
  if (xp.empty()) return 0.0;
  if (x < xp.front()) return left;
  if (x > xp.back()) return right;
  auto it = std::upper_bound(xp.begin(), xp.end(), x);
  if (it == xp.end()) return fp.back();
  const size_t j = static_cast<size_t>(it - xp.begin());
  if (j == 0) return fp.front();
  const double x0 = xp[j - 1], x1 = xp[j];
  if (x1 == x0) return fp[j];
  return fp[j - 1] + (fp[j] - fp[j - 1]) * (x - x0) / (x1 - x0);
}

}  // namespace

const std::array<float, kIouThresholds>& iou_thresholds() {
  static const std::array<float, kIouThresholds> t = [] {
    std::array<float, kIouThresholds> a{};
    for (int i = 0; i < kIouThresholds; ++i) a[i] = static_cast<float>(0.5 + 0.05 * i);
    return a;
  }();
  return t;
}

double box_iou(const BoxXyxy& a, const BoxXyxy& b) {
  const double iw = std::max(0.0, std::min(a.x2, b.x2) - std::max(a.x1, b.x1));
  const double ih = std::max(0.0, std::min(a.y2, b.y2) - std::max(a.y1, b.y1));
  const double inter = iw * ih;
  const double area_a = (a.x2 - a.x1) * (a.y2 - a.y1), area_b = (b.x2 - b.x1) * (b.y2 - b.y1);
  return inter / (area_a + area_b - inter + 1e-7);
}

std::vector<std::array<bool, kIouThresholds>> match_predictions(const std::vector<Prediction>& preds,
                                                                 const std::vector<Label>& labels) {
  std::vector<std::array<bool, kIouThresholds>> tp(preds.size());
  for (auto& row : tp) row.fill(false);
  if (preds.empty() || labels.empty()) return tp;
  // IoU [labels x detections], zero where classes differ.
  std::vector<double> iou(labels.size() * preds.size(), 0.0);
  for (size_t l = 0; l < labels.size(); ++l)
    for (size_t d = 0; d < preds.size(); ++d)
      if (labels[l].cls == preds[d].cls) iou[l * preds.size() + d] = box_iou(labels[l].box, preds[d].box);
  for (int t = 0; t < kIouThresholds; ++t)
    for (const IouMatch& m :
         match_by_iou(iou, labels.size(), preds.size(), iou_thresholds()[t], IouCut::kAtLeast, LabelPick::kLowestDetection))
      tp[m.det][t] = true;
  return tp;
}

void DetectionMetrics::add_image(const std::vector<Prediction>& preds, const std::vector<Label>& labels) {
  ++images_;
  for (const Label& l : labels) target_cls_.push_back(l.cls);
  if (preds.empty()) return;
  auto tp = match_predictions(preds, labels);
  for (size_t i = 0; i < preds.size(); ++i) {
    tp_.push_back(tp[i]);
    conf_.push_back(preds[i].conf);
    pred_cls_.push_back(preds[i].cls);
  }
}

ApResult DetectionMetrics::compute() const { return ap_per_class(tp_, conf_, pred_cls_, target_cls_); }

double curve_x(int g) { return g / static_cast<double>(kCurvePoints - 1); }

double compute_ap(const std::vector<double>& recall, const std::vector<double>& precision,
                  std::vector<double>* pr_curve) {
  std::vector<double> mrec{0.0}, mpre{1.0};
  mrec.insert(mrec.end(), recall.begin(), recall.end());
  mpre.insert(mpre.end(), precision.begin(), precision.end());
  mrec.push_back(1.0);
  mpre.push_back(0.0);
  // Precision envelope: running maximum from the right.
  for (size_t i = mpre.size() - 1; i > 0; --i) mpre[i - 1] = std::max(mpre[i - 1], mpre[i]);
  // np.trapz(np.interp(x, mrec, mpre), x) over x = linspace(0, 1, 101).
  double ap = 0.0, prev = 0.0;
  for (int i = 0; i <= 100; ++i) {
    const double x = i / 100.0;
    const double y = interp(x, mrec, mpre, mpre.front(), mpre.back());
    if (i > 0) ap += 0.5 * (y + prev) * 0.01;
    prev = y;
  }
  if (pr_curve) {  // np.interp(px, mrec, mpre)
    pr_curve->resize(kCurvePoints);
    for (int g = 0; g < kCurvePoints; ++g) (*pr_curve)[g] = interp(curve_x(g), mrec, mpre, mpre.front(), mpre.back());
  }
  return ap;
}

std::vector<double> smooth_box(const std::vector<double>& y, double fraction) {
  if (y.empty()) return {};
  const int nf = static_cast<int>(std::lround(static_cast<double>(y.size()) * fraction * 2)) / 2 + 1;
  std::vector<double> padded(nf / 2, y.front());
  padded.insert(padded.end(), y.begin(), y.end());
  padded.insert(padded.end(), nf / 2, y.back());
  std::vector<double> out(y.size());
  for (size_t g = 0; g < y.size(); ++g) {
    double s = 0;
    for (int k = 0; k < nf; ++k) s += padded[g + k];
    out[g] = s / nf;
  }
  return out;
}

ApResult ap_per_class(const std::vector<std::array<bool, kIouThresholds>>& tp, const std::vector<double>& conf,
                      const std::vector<int64_t>& pred_cls, const std::vector<int64_t>& target_cls) {
  ApResult res;
  std::vector<size_t> order(conf.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) { return conf[a] > conf[b]; });
  res.classes = target_cls;
  std::sort(res.classes.begin(), res.classes.end());
  res.classes.erase(std::unique(res.classes.begin(), res.classes.end()), res.classes.end());
  const size_t nc = res.classes.size();
  if (nc == 0) return res;
  // Curves on a 1000-point confidence grid, for P / R at the best F1.
  constexpr int kGrid = kCurvePoints;
  res.p_curve.assign(nc, std::vector<double>(kGrid, 0.0));
  res.r_curve = res.pr_curve = res.p_curve;
  std::vector<std::vector<double>>& p_curve = res.p_curve;
  std::vector<std::vector<double>>& r_curve = res.r_curve;
  res.ap.assign(nc, {});
  for (size_t ci = 0; ci < nc; ++ci) {
    const int64_t c = res.classes[ci];
    const double n_l = static_cast<double>(std::count(target_cls.begin(), target_cls.end(), c));
    res.instances.push_back(static_cast<int64_t>(n_l));
    std::vector<size_t> idx;
    for (size_t k : order)
      if (pred_cls[k] == c) idx.push_back(k);
    res.ap[ci].fill(0.0);
    if (idx.empty() || n_l == 0) continue;
    std::vector<double> confs;
    for (size_t k : idx) confs.push_back(conf[k]);
    for (int t = 0; t < kIouThresholds; ++t) {
      std::vector<double> recall, precision;
      double tpc = 0, fpc = 0;
      for (size_t k : idx) {
        if (tp[k][t]) tpc += 1; else fpc += 1;
        recall.push_back(tpc / (n_l + 1e-16));
        precision.push_back(tpc / (tpc + fpc));
      }
      res.ap[ci][t] = compute_ap(recall, precision, t == 0 ? &res.pr_curve[ci] : nullptr);
      if (t == 0) {
        // np.interp(-px, -conf, curve, left=...): conf is descending, so -conf ascends.
        std::vector<double> neg_conf;
        for (double v : confs) neg_conf.push_back(-v);
        for (int g = 0; g < kGrid; ++g) {
          const double px = curve_x(g);
          r_curve[ci][g] = interp(-px, neg_conf, recall, 0.0, recall.back());
          p_curve[ci][g] = interp(-px, neg_conf, precision, 1.0, precision.back());
        }
      }
    }
  }
  // Mean F1 over classes, smoothed with a 101-tap box filter (edges padded), argmax.
  res.f1_curve.assign(nc, std::vector<double>(kGrid, 0.0));
  std::vector<double> f1_mean(kGrid, 0.0);
  for (size_t ci = 0; ci < nc; ++ci)
    for (int g = 0; g < kGrid; ++g) {
      const double p = p_curve[ci][g], r = r_curve[ci][g];
      res.f1_curve[ci][g] = 2 * p * r / (p + r + 1e-16);
      f1_mean[g] += res.f1_curve[ci][g] / static_cast<double>(nc);
    }
  const std::vector<double> f1_smooth = smooth_box(f1_mean, 0.1);
  int best = 0;
  double best_v = -1;
  for (int g = 0; g < kGrid; ++g)
    if (f1_smooth[g] > best_v) {
      best_v = f1_smooth[g];
      best = g;
    }
  for (size_t ci = 0; ci < nc; ++ci) {
    const double p = p_curve[ci][best], r = r_curve[ci][best];
    res.precision.push_back(p);
    res.recall.push_back(r);
    res.f1.push_back(2 * p * r / (p + r + 1e-16));
    res.mp += p / static_cast<double>(nc);
    res.mr += r / static_cast<double>(nc);
  }
  for (size_t ci = 0; ci < nc; ++ci) {
    res.map50 += res.ap[ci][0] / static_cast<double>(nc);
    res.map75 += res.ap[ci][5] / static_cast<double>(nc);
    double s = 0;
    for (double v : res.ap[ci]) s += v;
    res.map50_95 += s / kIouThresholds / static_cast<double>(nc);
  }
  return res;
}

}  // namespace auxft::train
