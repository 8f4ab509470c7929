// YOLOv8 post-processing on plain arrays (see nn/yolo/postprocess.h).
//
// NMS follows ultralytics' non_max_suppression step by step (spec section 8):
//   1. candidates: anchors whose best class score is > conf;
//   2. rows (box xyxy, score, class): the best class only, or with
//      multi_label every (anchor, class) pair with score > conf, in anchor-
//      then class-major order (torch.where's order);
//   3. optional class filter; 4. keep the max_nms best rows;
//   5. per-class NMS by adding class * max_wh to the coordinates, greedy in
//      descending score, dropping IoU > iou (torchvision semantics);
//   6. the first max_det kept rows.
// Coordinates are float32 throughout, as in the reference, so the offset
// boxes round the same way.
#include "nn/yolo/postprocess.h"

#include "core/kernels/parallel.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numeric>
#include <stdexcept>

namespace auxft::nn {

Anchors make_anchors(const std::vector<std::array<int64_t, 2>>& level_hw, const std::vector<double>& strides,
                     double offset) {
  if (level_hw.size() != strides.size())
    throw std::invalid_argument("make_anchors: " + std::to_string(level_hw.size()) + " levels but " +
                                std::to_string(strides.size()) + " strides");
  Anchors a;
  for (size_t l = 0; l < level_hw.size(); ++l) {
    const auto [h, w] = level_hw[l];
    for (int64_t y = 0; y < h; ++y)
      for (int64_t x = 0; x < w; ++x) {
        a.x.push_back(static_cast<float>(static_cast<double>(x) + offset));
        a.y.push_back(static_cast<float>(static_cast<double>(y) + offset));
        a.stride.push_back(static_cast<float>(strides[l]));
      }
  }
  return a;
}

namespace {

template <typename T>
void decode_level(const T* map, int64_t hw, int64_t i0, int64_t i1, int64_t nc, int64_t reg_max, const Anchors& an,
                  int64_t a0, int64_t A, T* y) {
  // map [4 * reg_max + nc, hw] of one image; y [4 + nc, A] of the same image;
  // the anchors [i0, i1) of the level. Each anchor is decoded on its own, so
  // any split over threads gives the same bits.
  std::vector<double> p(static_cast<size_t>(reg_max));
  for (int64_t i = i0; i < i1; ++i) {
    double d[4];
    for (int side = 0; side < 4; ++side) {
      // DFL: softmax over the side's bins, then the expectation sum_k k p_k.
      double mx = -INFINITY;
      for (int64_t k = 0; k < reg_max; ++k) mx = std::max(mx, double(map[(side * reg_max + k) * hw + i]));
      double z = 0, e = 0;
      for (int64_t k = 0; k < reg_max; ++k) {
        p[k] = std::exp(double(map[(side * reg_max + k) * hw + i]) - mx);
        z += p[k];
      }
      for (int64_t k = 0; k < reg_max; ++k) e += double(k) * p[k] / z;
      d[side] = e;
    }
    const int64_t a = a0 + i;
    const double ax = an.x[a], ay = an.y[a], s = an.stride[a];
    const double x1 = ax - d[0], y1 = ay - d[1], x2 = ax + d[2], y2 = ay + d[3];
    y[0 * A + a] = static_cast<T>((x1 + x2) / 2 * s);
    y[1 * A + a] = static_cast<T>((y1 + y2) / 2 * s);
    y[2 * A + a] = static_cast<T>((x2 - x1) * s);
    y[3 * A + a] = static_cast<T>((y2 - y1) * s);
    for (int64_t c = 0; c < nc; ++c) {
      const double v = double(map[(4 * reg_max + c) * hw + i]);
      y[(4 + c) * A + a] = static_cast<T>(1.0 / (1.0 + std::exp(-v)));
    }
  }
}

}  // namespace

Tensor decode_raw_maps(const std::vector<Tensor>& maps, int64_t nc, const std::vector<double>& strides,
                       int64_t reg_max) {
  if (maps.empty() || maps.size() != strides.size())
    throw std::invalid_argument("decode_raw_maps: need one map per stride");
  const int64_t B = maps[0].size(0), no = 4 * reg_max + nc;
  std::vector<std::array<int64_t, 2>> hw;
  for (const Tensor& m : maps) {
    if (m.dim() != 4 || m.size(0) != B || m.size(1) != no)
      shape_error("decode_raw_maps", "map " + shape_str(m.shape()) + " is not [" + std::to_string(B) + ", " +
                                         std::to_string(no) + ", H, W]");
    hw.push_back({m.size(2), m.size(3)});
  }
  const Anchors an = make_anchors(hw, strides);
  const int64_t A = an.size();
  Tensor y = Tensor::empty({B, 4 + nc, A}, maps[0].dtype());
  dispatch_float("decode_raw_maps", y.dtype(), [&](auto tag) {
    using T = decltype(tag);
    int64_t a0 = 0;
    for (size_t l = 0; l < maps.size(); ++l) {
      const Tensor m = maps[l].is_contiguous() ? maps[l] : maps[l].contiguous_copy();
      const int64_t n = hw[l][0] * hw[l][1];
      // The double exps (DFL softmax, sigmoid) were ~5 % of a 640 eval
      // forward on the main thread alone: split the anchors over the threads.
      for (int64_t b = 0; b < B; ++b)
        parallel_for(n, 24 * no, [&](int64_t i0, int64_t i1) {
          decode_level<T>(m.data<T>() + b * no * n, n, i0, i1, nc, reg_max, an, a0, A, y.data<T>() + b * (4 + nc) * A);
        });
      a0 += n;
    }
  });
  return y;
}

std::vector<int64_t> nms_indices(const std::vector<std::array<float, 4>>& boxes, const std::vector<float>& scores,
                                 float iou_threshold) {
  const size_t n = boxes.size();
  std::vector<int64_t> order(n);
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int64_t a, int64_t b) { return scores[a] > scores[b]; });
  std::vector<float> area(n);
  for (size_t i = 0; i < n; ++i) area[i] = (boxes[i][2] - boxes[i][0]) * (boxes[i][3] - boxes[i][1]);
  std::vector<char> suppressed(n, 0);
  std::vector<int64_t> keep;
  for (size_t oi = 0; oi < n; ++oi) {
    const int64_t i = order[oi];
    if (suppressed[i]) continue;
    keep.push_back(i);
    const auto& bi = boxes[i];
    for (size_t oj = oi + 1; oj < n; ++oj) {
      const int64_t j = order[oj];
      if (suppressed[j]) continue;
      const auto& bj = boxes[j];
      const float w = std::max(0.0f, std::min(bi[2], bj[2]) - std::max(bi[0], bj[0]));
      const float h = std::max(0.0f, std::min(bi[3], bj[3]) - std::max(bi[1], bj[1]));
      const float inter = w * h;
      if (inter / (area[i] + area[j] - inter) > iou_threshold) suppressed[j] = 1;
    }
  }
  return keep;
}

std::vector<Detection> non_max_suppression(const float* pred, int64_t nc, int64_t A, int64_t rs,
                                           const NmsOptions& opt) {
  const bool multi_label = opt.multi_label && nc > 1;
  std::vector<Detection> rows;
  for (int64_t a = 0; a < A; ++a) {
    // 1. candidate test on the best class score.
    float best = -INFINITY;
    int best_c = 0;
    for (int64_t c = 0; c < nc; ++c) {
      const float s = pred[(4 + c) * rs + a];
      if (s > best) best = s, best_c = static_cast<int>(c);  // first max wins, as torch.max
    }
    if (!(best > opt.conf)) continue;
    // xywh -> xyxy in float32, as xywh2xyxy.
    const float cx = pred[a], cy = pred[rs + a], dw = pred[2 * rs + a] / 2, dh = pred[3 * rs + a] / 2;
    Detection d{cx - dw, cy - dh, cx + dw, cy + dh, best, best_c};
    if (multi_label) {
      for (int64_t c = 0; c < nc; ++c) {
        const float s = pred[(4 + c) * rs + a];
        if (s > opt.conf) rows.push_back({d.x1, d.y1, d.x2, d.y2, s, static_cast<int>(c)});
      }
    } else {
      rows.push_back(d);
    }
  }
  // 3. class filter.
  if (!opt.classes.empty())
    rows.erase(std::remove_if(rows.begin(), rows.end(),
                              [&](const Detection& d) {
                                return std::find(opt.classes.begin(), opt.classes.end(), d.cls) == opt.classes.end();
                              }),
               rows.end());
  if (rows.empty()) return {};
  // 4. the max_nms best rows.
  if (static_cast<int64_t>(rows.size()) > opt.max_nms) {
    std::stable_sort(rows.begin(), rows.end(), [](const Detection& a, const Detection& b) { return a.conf > b.conf; });
    rows.resize(static_cast<size_t>(opt.max_nms));
  }
  // 5. per-class NMS by coordinate offset.
  std::vector<std::array<float, 4>> boxes(rows.size());
  std::vector<float> scores(rows.size());
  for (size_t i = 0; i < rows.size(); ++i) {
    const float off = opt.agnostic ? 0.0f : static_cast<float>(rows[i].cls) * opt.max_wh;
    boxes[i] = {rows[i].x1 + off, rows[i].y1 + off, rows[i].x2 + off, rows[i].y2 + off};
    scores[i] = rows[i].conf;
  }
  std::vector<int64_t> keep = nms_indices(boxes, scores, opt.iou);
  // 6. at most max_det, already in descending score order.
  if (static_cast<int64_t>(keep.size()) > opt.max_det) keep.resize(static_cast<size_t>(opt.max_det));
  std::vector<Detection> out;
  out.reserve(keep.size());
  for (int64_t i : keep) out.push_back(rows[i]);
  return out;
}

std::vector<std::vector<Detection>> non_max_suppression(const Tensor& y, const NmsOptions& opt) {
  if (y.dim() != 3 || y.size(1) < 5)
    shape_error("non_max_suppression", "expected [B, 4 + nc, A], got " + shape_str(y.shape()));
  const Tensor f = y.dtype() == DType::f32 && y.is_contiguous() ? y : y.to(DType::f32).contiguous_copy();
  const int64_t B = f.size(0), nc = f.size(1) - 4, A = f.size(2);
  std::vector<std::vector<Detection>> out;
  for (int64_t b = 0; b < B; ++b) out.push_back(non_max_suppression(f.data<float>() + b * (4 + nc) * A, nc, A, A, opt));
  return out;
}

void scale_boxes(std::vector<Detection>& dets, int64_t in_h, int64_t in_w, int64_t h0, int64_t w0,
                 std::optional<RatioPad> ratio_pad) {
  double gain, px, py;
  if (ratio_pad) {
    gain = ratio_pad->gain;
    px = ratio_pad->pad_x;
    py = ratio_pad->pad_y;
  } else {
    gain = std::min(double(in_h) / double(h0), double(in_w) / double(w0));
    // Python round (ties to even) = nearbyint in the default rounding mode.
    px = std::nearbyint((double(in_w) - double(w0) * gain) / 2 - 0.1);
    py = std::nearbyint((double(in_h) - double(h0) * gain) / 2 - 0.1);
  }
  auto clip = [](double v, double hi) { return static_cast<float>(std::clamp(v, 0.0, hi)); };
  for (Detection& d : dets) {
    d.x1 = clip((d.x1 - px) / gain, double(w0));
    d.x2 = clip((d.x2 - px) / gain, double(w0));
    d.y1 = clip((d.y1 - py) / gain, double(h0));
    d.y2 = clip((d.y2 - py) / gain, double(h0));
  }
}

std::string yolo_txt_line(const Detection& d, int64_t h0, int64_t w0) {
  const double cx = (double(d.x1) + d.x2) / 2 / double(w0), cy = (double(d.y1) + d.y2) / 2 / double(h0);
  const double w = (double(d.x2) - d.x1) / double(w0), h = (double(d.y2) - d.y1) / double(h0);
  char buf[160];
  std::snprintf(buf, sizeof buf, "%d %g %g %g %g %g", d.cls, cx, cy, w, h, double(d.conf));
  return buf;
}

}  // namespace auxft::nn
