#include "train/assigner.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include "train/box_ops.h"

namespace auxft::train {

template <typename T>
Assignment<T> assign_task_aligned(const T* scores, const T* pred_boxes, const T* anchors, int64_t A, int64_t nc,
                                  const std::vector<int64_t>& gt_labels, const std::vector<T>& gt_boxes,
                                  const std::vector<uint8_t>& gt_valid, const AssignerConfig& cfg) {
  const int64_t M = static_cast<int64_t>(gt_labels.size());
  Assignment<T> out;
  out.target_labels.assign(A, 0);
  out.target_boxes.assign(A * 4, T(0));
  out.target_scores.assign(A * nc, T(0));
  out.fg_mask.assign(A, 0);
  out.target_gt_idx.assign(A, 0);
  if (M == 0) return out;  // every anchor is background

  // 1-2. In-box candidates and their metrics (0 outside the box or for padding).
  std::vector<T> overlap(M * A, T(0)), metric(M * A, T(0));
  std::vector<uint8_t> in_gt(M * A, 0);
  for (int64_t j = 0; j < M; ++j) {
    if (!gt_valid[j]) continue;
    const T* g = &gt_boxes[j * 4];
    const int64_t cls = gt_labels[j];
    for (int64_t a = 0; a < A; ++a) {
      const T ax = anchors[a * 2], ay = anchors[a * 2 + 1];
      const T d = std::min(std::min(ax - g[0], ay - g[1]), std::min(g[2] - ax, g[3] - ay));
      if (!(d > T(cfg.eps))) continue;
      in_gt[j * A + a] = 1;
      const T o = std::max(ciou<T>(g, pred_boxes + a * 4), T(0));
      overlap[j * A + a] = o;
      metric[j * A + a] = std::pow(scores[a * nc + cls], T(cfg.alpha)) * std::pow(o, T(cfg.beta));
    }
  }

  // 3. Top-k anchors per valid gt by metric (ties: lower anchor index first),
  //    kept only where the anchor lies inside the box.
  std::vector<uint8_t> pos(M * A, 0);
  const int64_t k = std::min<int64_t>(cfg.topk, A);
  std::vector<int64_t> idx(A);
  for (int64_t j = 0; j < M; ++j) {
    if (!gt_valid[j]) continue;
    const T* m = &metric[j * A];
    std::iota(idx.begin(), idx.end(), 0);
    std::partial_sort(idx.begin(), idx.begin() + k, idx.end(),
                      [m](int64_t x, int64_t y) { return m[x] > m[y] || (m[x] == m[y] && x < y); });
    for (int64_t i = 0; i < k; ++i)
      if (in_gt[j * A + idx[i]]) pos[j * A + idx[i]] = 1;
  }

  // 4. Anchors claimed by several gts go to the gt of highest overlap (first on ties).
  for (int64_t a = 0; a < A; ++a) {
    int64_t claims = 0, owner = 0;
    for (int64_t j = 0; j < M; ++j)
      if (pos[j * A + a]) {
        claims++;
        owner = j;
      }
    if (claims == 0) continue;
    if (claims > 1) {
      owner = 0;
      for (int64_t j = 1; j < M; ++j)
        if (overlap[j * A + a] > overlap[owner * A + a]) owner = j;
      for (int64_t j = 0; j < M; ++j) pos[j * A + a] = j == owner;
    }
    out.fg_mask[a] = 1;
    out.target_gt_idx[a] = owner;
  }

  // 5. Targets from the assigned gt.
  for (int64_t a = 0; a < A; ++a) {
    const int64_t j = out.target_gt_idx[a];
    out.target_labels[a] = std::max<int64_t>(gt_labels[j], 0);
    for (int c = 0; c < 4; ++c) out.target_boxes[a * 4 + c] = gt_boxes[j * 4 + c];
  }

  // 6. Normalise: each positive anchor's one-hot score becomes t * U_j / (T_j + eps),
  //    U_j / T_j the gt's best overlap / metric over its final positives.
  std::vector<T> best_metric(M, T(0)), best_overlap(M, T(0));
  for (int64_t j = 0; j < M; ++j)
    for (int64_t a = 0; a < A; ++a)
      if (pos[j * A + a]) {
        best_metric[j] = std::max(best_metric[j], metric[j * A + a]);
        best_overlap[j] = std::max(best_overlap[j], overlap[j * A + a]);
      }
  for (int64_t a = 0; a < A; ++a) {
    if (!out.fg_mask[a]) continue;
    const int64_t j = out.target_gt_idx[a];
    const T norm = metric[j * A + a] * best_overlap[j] / (best_metric[j] + T(cfg.eps));
    out.target_scores[a * nc + out.target_labels[a]] = norm;
  }
  return out;
}

template Assignment<float> assign_task_aligned<float>(const float*, const float*, const float*, int64_t, int64_t,
                                                      const std::vector<int64_t>&, const std::vector<float>&,
                                                      const std::vector<uint8_t>&, const AssignerConfig&);
template Assignment<double> assign_task_aligned<double>(const double*, const double*, const double*, int64_t,
                                                        int64_t, const std::vector<int64_t>&,
                                                        const std::vector<double>&, const std::vector<uint8_t>&,
                                                        const AssignerConfig&);

}  // namespace auxft::train
