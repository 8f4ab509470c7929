// Post-processing on hand-made arrays: NMS exactly as ultralytics (strict
// thresholds, per-class offsets, multi-label, caps), scale_boxes, anchors and
// the reference decoding.
#include <gtest/gtest.h>

#include <cmath>

#include "nn/yolo/postprocess.h"

namespace auxft::nn {
namespace {

// Builds a [4 + nc, A] prediction from (cx, cy, w, h, scores...) columns.
struct Pred {
  int64_t nc;
  std::vector<std::vector<float>> cols;
  void add(float cx, float cy, float w, float h, std::vector<float> scores) {
    std::vector<float> c{cx, cy, w, h};
    c.insert(c.end(), scores.begin(), scores.end());
    cols.push_back(c);
  }
  std::vector<float> rows() const {
    const size_t A = cols.size();
    std::vector<float> r((4 + nc) * A);
    for (size_t a = 0; a < A; ++a)
      for (int64_t k = 0; k < 4 + nc; ++k) r[k * A + a] = cols[a][k];
    return r;
  }
  std::vector<Detection> nms(const NmsOptions& o = {}) const {
    const std::vector<float> r = rows();
    return non_max_suppression(r.data(), nc, static_cast<int64_t>(cols.size()), static_cast<int64_t>(cols.size()), o);
  }
};

TEST(Nms, suppresses_overlaps_within_a_class_and_sorts_by_score) {
  Pred p{2, {}};
  p.add(50, 50, 20, 20, {0.6f, 0.1f});   // suppressed by the next (IoU 0.82)
  p.add(51, 50, 20, 20, {0.9f, 0.2f});
  p.add(200, 50, 20, 20, {0.1f, 0.7f});  // far away, other class
  const auto d = p.nms();
  ASSERT_EQ(d.size(), 2u);
  EXPECT_FLOAT_EQ(d[0].conf, 0.9f);
  EXPECT_EQ(d[0].cls, 0);
  EXPECT_FLOAT_EQ(d[0].x1, 41.0f);
  EXPECT_FLOAT_EQ(d[0].y1, 40.0f);
  EXPECT_FLOAT_EQ(d[0].x2, 61.0f);
  EXPECT_FLOAT_EQ(d[0].y2, 60.0f);
  EXPECT_FLOAT_EQ(d[1].conf, 0.7f);
  EXPECT_EQ(d[1].cls, 1);
}

TEST(Nms, classes_are_separated_by_the_offset_unless_agnostic) {
  Pred p{3, {}};
  p.add(50, 50, 20, 20, {0.9f, 0.0f, 0.0f});
  p.add(50, 50, 20, 20, {0.0f, 0.0f, 0.8f});  // same box, other class
  EXPECT_EQ(p.nms().size(), 2u);
  NmsOptions ag;
  ag.agnostic = true;
  const auto d = p.nms(ag);
  ASSERT_EQ(d.size(), 1u);
  EXPECT_EQ(d[0].cls, 0);
}

TEST(Nms, thresholds_are_strict) {
  Pred p{1, {}};
  p.add(2, 0.5f, 4, 1, {0.5f});     // [0, 0, 4, 1], area 4
  p.add(1, 0.5f, 2, 1, {0.4f});     // [0, 0, 2, 1]: IoU exactly 0.5
  p.add(100, 100, 5, 5, {0.25f});   // score exactly conf: dropped
  NmsOptions o;
  o.iou = 0.5f;
  EXPECT_EQ(p.nms(o).size(), 2u);   // IoU 0.5 is not > 0.5
  o.iou = 0.49f;
  EXPECT_EQ(p.nms(o).size(), 1u);
  o.conf = 0.2f;
  EXPECT_EQ(p.nms(o).size(), 2u);   // now the 0.25 box passes
}

TEST(Nms, multi_label_emits_every_class_above_conf) {
  Pred p{3, {}};
  p.add(50, 50, 20, 20, {0.6f, 0.2f, 0.9f});
  NmsOptions o;
  o.multi_label = true;
  const auto d = p.nms(o);
  ASSERT_EQ(d.size(), 2u);  // class 1 (0.2) is below conf 0.25; the others overlap but differ in class
  EXPECT_EQ(d[0].cls, 2);
  EXPECT_EQ(d[1].cls, 0);
  o.conf = 0.1f;
  EXPECT_EQ(p.nms(o).size(), 3u);
  // Single-label: only the best class.
  const auto s = p.nms();
  ASSERT_EQ(s.size(), 1u);
  EXPECT_EQ(s[0].cls, 2);
  // multi_label is ignored for nc = 1 (nothing changes there).
  Pred q{1, {}};
  q.add(5, 5, 2, 2, {0.9f});
  EXPECT_EQ(q.nms(o).size(), 1u);
}

TEST(Nms, class_filter_and_caps) {
  Pred p{2, {}};
  for (int i = 0; i < 10; ++i) p.add(30.0f * i, 10, 10, 10, {0.3f + 0.05f * i, 0.0f});
  p.add(500, 500, 10, 10, {0.0f, 0.99f});
  NmsOptions o;
  o.max_det = 3;
  auto d = p.nms(o);
  ASSERT_EQ(d.size(), 3u);
  EXPECT_FLOAT_EQ(d[0].conf, 0.99f);
  EXPECT_FLOAT_EQ(d[1].conf, 0.75f);
  EXPECT_FLOAT_EQ(d[2].conf, 0.70f);
  o = {};
  o.classes = {0};
  EXPECT_EQ(p.nms(o).size(), 10u);
  o.max_nms = 4;  // the 4 best rows survive to NMS
  d = p.nms(o);
  ASSERT_EQ(d.size(), 4u);
  EXPECT_FLOAT_EQ(d[3].conf, 0.6f);
}

TEST(Nms, batched_tensor_interface) {
  Pred p{1, {}};
  p.add(10, 10, 4, 4, {0.9f});
  p.add(40, 10, 4, 4, {0.1f});
  const std::vector<float> r = p.rows();
  std::vector<double> two(r.begin(), r.end());
  two.insert(two.end(), r.begin(), r.end());
  two[4 * 2 + 1 + 10] = 0.95;  // second image: raise the second anchor's score
  const Tensor y = Tensor::from_vector(two, {2, 5, 2});
  const auto out = non_max_suppression(y);
  ASSERT_EQ(out.size(), 2u);
  EXPECT_EQ(out[0].size(), 1u);
  EXPECT_EQ(out[1].size(), 2u);
  EXPECT_THROW(non_max_suppression(Tensor::zeros({5, 2})), std::invalid_argument);
}

TEST(Nms, nms_indices_is_greedy_in_score_order) {
  const std::vector<std::array<float, 4>> b = {{0, 0, 10, 10}, {1, 1, 11, 11}, {20, 20, 30, 30}, {2, 0, 12, 10}};
  const std::vector<float> s = {0.5f, 0.9f, 0.3f, 0.8f};
  // 1 (0.9) kept; 3 overlaps 1 by 0.68 -> dropped at 0.5; 0 overlaps 1 by 0.68 -> dropped; 2 kept.
  EXPECT_EQ(nms_indices(b, s, 0.5f), (std::vector<int64_t>{1, 2}));
  EXPECT_EQ(nms_indices(b, s, 0.9f), (std::vector<int64_t>{1, 3, 0, 2}));
}

TEST(ScaleBoxes, undoes_the_letterbox_and_clips) {
  // 640 x 480 (w x h) image letterboxed into 640 x 640: gain 1, 80 px top.
  std::vector<Detection> d = {{100, 180, 200, 280, 0.9f, 0}, {-5, 60, 700, 700, 0.5f, 1}};
  scale_boxes(d, 640, 640, 480, 640);
  EXPECT_FLOAT_EQ(d[0].x1, 100);
  EXPECT_FLOAT_EQ(d[0].y1, 100);
  EXPECT_FLOAT_EQ(d[0].x2, 200);
  EXPECT_FLOAT_EQ(d[0].y2, 200);
  EXPECT_FLOAT_EQ(d[1].x1, 0);    // clipped to [0, W0]
  EXPECT_FLOAT_EQ(d[1].y1, 0);
  EXPECT_FLOAT_EQ(d[1].x2, 640);  // W0, not W0 - 1
  EXPECT_FLOAT_EQ(d[1].y2, 480);
  // 1280 x 720 into 640 x 640: gain 0.5, pad_y = round(139.9) = 140.
  std::vector<Detection> e = {{100, 240, 300, 440, 0.9f, 0}};
  scale_boxes(e, 640, 640, 720, 1280);
  EXPECT_FLOAT_EQ(e[0].x1, 200);
  EXPECT_FLOAT_EQ(e[0].y1, 200);
  EXPECT_FLOAT_EQ(e[0].x2, 600);
  EXPECT_FLOAT_EQ(e[0].y2, 600);
  // Explicit ratio_pad (validation): gain and (left, top) as given.
  std::vector<Detection> f = {{26, 36, 46, 56, 0.9f, 0}};
  scale_boxes(f, 672, 672, 500, 500, RatioPad{2.0, 6.0, 16.0});
  EXPECT_FLOAT_EQ(f[0].x1, 10);
  EXPECT_FLOAT_EQ(f[0].y1, 10);
  EXPECT_FLOAT_EQ(f[0].x2, 20);
  EXPECT_FLOAT_EQ(f[0].y2, 20);
}

TEST(Anchors, level_major_row_major_with_half_offset) {
  const Anchors a = make_anchors({{80, 80}, {40, 40}, {20, 20}}, {8, 16, 32});
  ASSERT_EQ(a.size(), 8400);
  EXPECT_EQ(a.x[0], 0.5f);
  EXPECT_EQ(a.y[0], 0.5f);
  EXPECT_EQ(a.stride[0], 8.0f);
  EXPECT_EQ(a.x[1], 1.5f);
  EXPECT_EQ(a.y[80], 1.5f);  // second row
  EXPECT_EQ(a.x[80], 0.5f);
  EXPECT_EQ(a.stride[6400], 16.0f);
  EXPECT_EQ(a.x[6400], 0.5f);
  EXPECT_EQ(a.x[8399], 19.5f);
  EXPECT_EQ(a.y[8399], 19.5f);
  EXPECT_EQ(a.stride[8399], 32.0f);
  EXPECT_EQ(make_anchors({{84, 84}, {42, 42}, {21, 21}}, {8, 16, 32}).size(), 9261);
  EXPECT_EQ(make_anchors({{48, 84}, {24, 42}, {12, 21}}, {8, 16, 32}).size(), 48 * 84 + 24 * 42 + 12 * 21);
}

TEST(DecodeRawMaps, dfl_expectation_dist2bbox_and_stride) {
  // One 1x2 level, stride 8, nc = 1. Anchor 0: all-zero logits -> uniform
  // bins -> every distance 7.5; anchor 1: a dominant bin per side.
  std::vector<double> m(65 * 2, 0.0);
  const int side_bin[4] = {3, 1, 0, 15};
  for (int s = 0; s < 4; ++s) m[(s * 16 + side_bin[s]) * 2 + 1] = 60.0;  // softmax ~ one-hot
  m[64 * 2 + 0] = 0.0;
  m[64 * 2 + 1] = std::log(3.0);  // sigmoid = 0.75
  const Tensor y = decode_raw_maps({Tensor::from_vector(m, {1, 65, 1, 2}, DType::f64)}, 1, {8.0});
  ASSERT_EQ(y.shape(), (Shape{1, 5, 2}));
  // anchor 0 at (0.5, 0.5): x1 = -7, x2 = 8 -> cx = 0.5, w = 15 (grid) -> x 8.
  EXPECT_NEAR(y.at({0, 0, 0}), 4.0, 1e-12);
  EXPECT_NEAR(y.at({0, 1, 0}), 4.0, 1e-12);
  EXPECT_NEAR(y.at({0, 2, 0}), 120.0, 1e-12);
  EXPECT_NEAR(y.at({0, 3, 0}), 120.0, 1e-12);
  EXPECT_NEAR(y.at({0, 4, 0}), 0.5, 1e-12);
  // anchor 1 at (1.5, 0.5): l=3, t=1, r=0, b=15 -> x1 -1.5, x2 1.5, y1 -0.5, y2 15.5.
  EXPECT_NEAR(y.at({0, 0, 1}), 0.0 * 8, 1e-9);
  EXPECT_NEAR(y.at({0, 1, 1}), 7.5 * 8, 1e-9);
  EXPECT_NEAR(y.at({0, 2, 1}), 3.0 * 8, 1e-9);
  EXPECT_NEAR(y.at({0, 3, 1}), 16.0 * 8, 1e-9);
  EXPECT_NEAR(y.at({0, 4, 1}), 0.75, 1e-12);
}

TEST(YoloTxt, normalised_centre_format_with_conf) {
  const Detection d{100, 50, 300, 150, 0.875f, 3};
  EXPECT_EQ(yolo_txt_line(d, 200, 400), "3 0.5 0.5 0.5 0.5 0.875");
  const Detection e{0, 0, 1, 1, 0.5f, 0};
  EXPECT_EQ(yolo_txt_line(e, 3, 3), "0 0.166667 0.166667 0.333333 0.333333 0.5");
}

}  // namespace
}  // namespace auxft::nn
