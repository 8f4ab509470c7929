#include "train/detection_loss.h"

#include <cmath>
#include <string>

#include "core/autograd/grad_mode.h"
#include "core/ops/ops.h"
#include "train/box_ops.h"

namespace auxft::train {
namespace {

// Anchor centres (x + 0.5, y + 0.5) in grid units and their strides, level
// by level, row-major inside a level (make_anchors).
struct Anchors {
  std::vector<double> points;  // [A, 2] grid units
  std::vector<double> stride;  // [A]
};

Anchors make_anchors(const std::vector<Tensor>& maps, const std::vector<int64_t>& strides) {
  Anchors an;
  for (size_t l = 0; l < maps.size(); ++l) {
    const int64_t H = maps[l].size(2), W = maps[l].size(3);
    for (int64_t y = 0; y < H; ++y)
      for (int64_t x = 0; x < W; ++x) {
        an.points.push_back(x + 0.5);
        an.points.push_back(y + 0.5);
        an.stride.push_back(static_cast<double>(strides[l]));
      }
  }
  return an;
}

// DFL expectation of one side's reg_max logits (softmax, then sum k * p_k).
template <typename T>
T dfl_expectation(const T* logits, int64_t reg_max) {
  T mx = logits[0];
  for (int64_t k = 1; k < reg_max; ++k) mx = std::max(mx, logits[k]);
  T z = 0, e = 0;
  for (int64_t k = 0; k < reg_max; ++k) {
    const T p = std::exp(logits[k] - mx);
    z += p;
    e += p * static_cast<T>(k);
  }
  return e / z;
}

}  // namespace

DetectionLossResult detection_loss(const std::vector<Tensor>& maps, const std::vector<TargetBox>& targets,
                                   const DetectionLossConfig& cfg) {
  const char* op = "detection_loss";
  if (maps.size() != cfg.strides.size())
    shape_error(op, std::to_string(maps.size()) + " maps for " + std::to_string(cfg.strides.size()) + " strides");
  const int64_t B = maps[0].size(0), no = 4 * cfg.reg_max + cfg.nc;
  for (const Tensor& m : maps)
    if (m.dim() != 4 || m.size(0) != B || m.size(1) != no)
      shape_error(op, "each map must be [" + std::to_string(B) + ", " + std::to_string(no) + ", H, W], got " +
                          shape_str(m.shape()));
  const DType dt = maps[0].dtype();
  const double img_h = static_cast<double>(maps[0].size(2) * cfg.strides[0]);
  const double img_w = static_cast<double>(maps[0].size(3) * cfg.strides[0]);

  // [B, no, A] -> [B, A, no], split into box distributions and class logits.
  std::vector<Tensor> flat;
  for (const Tensor& m : maps) flat.push_back(reshape(m, {B, no, -1}));
  Tensor pred = contiguous(permute(concat(flat, 2), {0, 2, 1}));
  const int64_t A = pred.size(1);
  std::vector<Tensor> parts = split(pred, {4 * cfg.reg_max, cfg.nc}, 2);
  Tensor pred_distri = parts[0], pred_scores = parts[1];
  const Anchors an = make_anchors(maps, cfg.strides);

  // Ground truth per image, in input pixels (xyxy), padded to M rows.
  std::vector<std::vector<const TargetBox*>> per_image(B);
  for (const TargetBox& t : targets) {
    if (t.batch_index < 0 || t.batch_index >= B)
      shape_error(op, "target batch index " + std::to_string(t.batch_index) + " outside a batch of " + std::to_string(B));
    if (t.cls < 0 || t.cls >= cfg.nc)
      shape_error(op, "target class " + std::to_string(t.cls) + " outside [0, " + std::to_string(cfg.nc) + ")");
    per_image[t.batch_index].push_back(&t);
  }
  size_t M = 0;
  for (auto& v : per_image) M = std::max(M, v.size());

  DetectionLossResult res;
  std::vector<double> target_scores(B * A * cfg.nc, 0.0);
  std::vector<int64_t> fg_index;            // flattened b * A + a
  std::vector<double> fg_boxes, fg_weight;  // target boxes (grid units) and weights of fg anchors

  dispatch_float(op, dt, [&](auto tag) {
    using T = decltype(tag);
    const T* pd = pred.data<T>();
    std::vector<T> anchors_px(A * 2);
    for (int64_t a = 0; a < A; ++a)
      for (int c = 0; c < 2; ++c) anchors_px[a * 2 + c] = static_cast<T>(an.points[a * 2 + c] * an.stride[a]);
    std::vector<T> scores(A * cfg.nc), boxes(A * 4);
    for (int64_t b = 0; b < B; ++b) {
      // Detached predictions for the assigner: probabilities and pixel boxes.
      for (int64_t a = 0; a < A; ++a) {
        const T* row = pd + (b * A + a) * no;
        for (int64_t c = 0; c < cfg.nc; ++c)
          scores[a * cfg.nc + c] = T(1) / (T(1) + std::exp(-row[4 * cfg.reg_max + c]));
        T d[4];
        for (int s = 0; s < 4; ++s) d[s] = dfl_expectation(row + s * cfg.reg_max, cfg.reg_max);
        const T ax = static_cast<T>(an.points[a * 2]), ay = static_cast<T>(an.points[a * 2 + 1]);
        const T st = static_cast<T>(an.stride[a]);
        boxes[a * 4 + 0] = (ax - d[0]) * st;
        boxes[a * 4 + 1] = (ay - d[1]) * st;
        boxes[a * 4 + 2] = (ax + d[2]) * st;
        boxes[a * 4 + 3] = (ay + d[3]) * st;
      }
      std::vector<int64_t> labels(M, 0);
      std::vector<T> gt(M * 4, T(0));
      std::vector<uint8_t> valid(M, 0);
      for (size_t j = 0; j < per_image[b].size(); ++j) {
        const TargetBox& t = *per_image[b][j];
        labels[j] = t.cls;
        gt[j * 4 + 0] = static_cast<T>((t.cx - t.w / 2) * img_w);
        gt[j * 4 + 1] = static_cast<T>((t.cy - t.h / 2) * img_h);
        gt[j * 4 + 2] = static_cast<T>((t.cx + t.w / 2) * img_w);
        gt[j * 4 + 3] = static_cast<T>((t.cy + t.h / 2) * img_h);
        // mask_gt: a row whose coordinates sum to 0 counts as padding (as ultralytics).
        valid[j] = (gt[j * 4] + gt[j * 4 + 1] + gt[j * 4 + 2] + gt[j * 4 + 3]) > T(0);
      }
      Assignment<T> asg = assign_task_aligned<T>(scores.data(), boxes.data(), anchors_px.data(), A, cfg.nc, labels,
                                                 gt, valid, cfg.assigner);
      for (int64_t i = 0; i < A * cfg.nc; ++i) target_scores[b * A * cfg.nc + i] = asg.target_scores[i];
      for (int64_t a = 0; a < A; ++a) {
        if (!asg.fg_mask[a]) continue;
        fg_index.push_back(b * A + a);
        for (int c = 0; c < 4; ++c) fg_boxes.push_back(static_cast<double>(asg.target_boxes[a * 4 + c]) / an.stride[a]);
        double w = 0;
        for (int64_t c = 0; c < cfg.nc; ++c) w += static_cast<double>(asg.target_scores[a * cfg.nc + c]);
        fg_weight.push_back(w);
      }
    }
  });

  double score_sum = 0;
  for (double v : target_scores) score_sum += v;
  const double S = std::max(score_sum, 1.0);
  const int64_t nfg = static_cast<int64_t>(fg_index.size());
  res.num_foreground = nfg;
  res.target_score_sum = score_sum;

  // Classification: BCE over every anchor and class, / S.
  Tensor ts = Tensor::from_vector(target_scores, {B, A, cfg.nc}, dt);
  Tensor loss_cls = bce_with_logits(pred_scores, ts, Reduction::sum) * (1.0 / S);

  Tensor loss_box = Tensor::zeros({}, dt), loss_dfl = Tensor::zeros({}, dt);
  if (nfg > 0) {
    Tensor idx = Tensor::from_indices(fg_index, {nfg});
    Tensor logits = reshape(index_select(reshape(pred_distri, {B * A, 4 * cfg.reg_max}), 0, idx), {nfg, 4, cfg.reg_max});
    // Decode the foreground predictions (grid units, xyxy) through the tape.
    std::vector<double> proj(cfg.reg_max), anc(nfg * 2);
    for (int64_t k = 0; k < cfg.reg_max; ++k) proj[k] = static_cast<double>(k);
    for (int64_t i = 0; i < nfg; ++i)
      for (int c = 0; c < 2; ++c) anc[i * 2 + c] = an.points[(fg_index[i] % A) * 2 + c];
    Tensor dist = sum(softmax(logits, -1) * Tensor::from_vector(proj, {cfg.reg_max}, dt), {-1});  // [nfg, 4]
    Tensor anchor_t = Tensor::from_vector(anc, {nfg, 2}, dt);
    Tensor pred_box = concat({anchor_t - narrow(dist, 1, 0, 2), anchor_t + narrow(dist, 1, 2, 2)}, 1);
    Tensor target_box = Tensor::from_vector(fg_boxes, {nfg, 4}, dt);
    Tensor weight = Tensor::from_vector(fg_weight, {nfg}, dt);
    loss_box = sum(weight - ciou(pred_box, target_box) * weight) * (1.0 / S);  // sum (1 - CIoU) w / S

    // DFL: soft cross-entropy with weights (wl, wr) on the two bins around
    // each clamped target distance, averaged over the 4 sides.
    const double hi = static_cast<double>(cfg.reg_max - 1) - 0.01;
    std::vector<double> soft(nfg * 4 * cfg.reg_max, 0.0);
    for (int64_t i = 0; i < nfg; ++i) {
      const double ax = anc[i * 2], ay = anc[i * 2 + 1];
      const double* tb = &fg_boxes[i * 4];
      const double ltrb[4] = {ax - tb[0], ay - tb[1], tb[2] - ax, tb[3] - ay};
      for (int s = 0; s < 4; ++s) {
        const double tau = std::min(std::max(ltrb[s], 0.0), hi);
        const int64_t tl = static_cast<int64_t>(std::floor(tau));
        const double wl = static_cast<double>(tl + 1) - tau;
        soft[(i * 4 + s) * cfg.reg_max + tl] += wl;
        soft[(i * 4 + s) * cfg.reg_max + tl + 1] += 1.0 - wl;
      }
    }
    Tensor ce = cross_entropy_soft(logits, Tensor::from_vector(soft, {nfg, 4, cfg.reg_max}, dt), -1, Reduction::none);
    loss_dfl = sum(mean(ce, {1}) * weight) * (1.0 / S);
  }

  Tensor items = loss_box * cfg.box_gain + loss_cls * cfg.cls_gain + loss_dfl * cfg.dfl_gain;
  res.total = items * static_cast<double>(B);
  res.box = loss_box.item() * cfg.box_gain;
  res.cls = loss_cls.item() * cfg.cls_gain;
  res.dfl = loss_dfl.item() * cfg.dfl_gain;
  return res;
}

}  // namespace auxft::train
