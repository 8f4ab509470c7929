// Detect and DFL (see nn/yolo/detect.h).
#include "nn/yolo/detect.h"

#include <algorithm>
#include <cmath>

#include "core/autograd/grad_mode.h"
#include "core/autograd/tape.h"
#include "nn/frozen/builder.h"
#include "nn/yolo/postprocess.h"

namespace auxft::nn {

DFL::DFL(int64_t reg_max_) : reg_max(reg_max_) {
  conv = register_module("conv", std::make_shared<Conv2d>(reg_max, 1, 1, 1, 0, false, nullptr));
  std::vector<double> w(static_cast<size_t>(reg_max));
  for (int64_t k = 0; k < reg_max; ++k) w[k] = double(k);
  conv->freeze();  // requires_grad False in ultralytics, and the trainer freezes ".dfl"
  conv->weight.copy_(Tensor::from_vector(w, {1, reg_max, 1, 1}));
}

Tensor DFL::forward_impl(const Tensor& box) {
  const int64_t B = box.size(0), A = box.size(2);
  // [B, 4*reg_max, A] -> [B, 4, reg_max, A]: side-major bins, softmax over the bins.
  Tensor p = softmax(reshape(box, {B, 4, reg_max, A}), 2);
  // The 1x1 conv with weight 0..reg_max-1 is the expectation sum_k k p_k.
  Tensor w = reshape(conv->weight, {1, 1, reg_max, 1});
  return sum(mul(p, w), {2});
}

Detect::Detect(int64_t nc_, const std::vector<int64_t>& ch, Generator* gen) : nc(nc_), no(nc_ + 4 * 16) {
  const int64_t c2 = std::max({int64_t{16}, ch[0] / 4, 4 * reg_max});
  const int64_t c3 = std::max(ch[0], std::min(nc, int64_t{100}));
  cv2 = register_module("cv2", std::make_shared<ModuleList>());
  cv3 = register_module("cv3", std::make_shared<ModuleList>());
  for (int64_t c : ch) {
    auto box = std::make_shared<Sequential>();
    box->push_back(std::make_shared<Conv>(c, c2, 3, 1, gen));
    box->push_back(std::make_shared<Conv>(c2, c2, 3, 1, gen));
    box->push_back(std::make_shared<Conv2d>(c2, 4 * reg_max, 1, 1, 0, true, gen));
    cv2->push_back(box);
    box_.push_back(box);
    auto cls = std::make_shared<Sequential>();
    cls->push_back(std::make_shared<Conv>(c, c3, 3, 1, gen));
    cls->push_back(std::make_shared<Conv>(c3, c3, 3, 1, gen));
    cls->push_back(std::make_shared<Conv2d>(c3, nc, 1, 1, 0, true, gen));
    cv3->push_back(cls);
    cls_.push_back(cls);
  }
  dfl = register_module("dfl", std::make_shared<DFL>(reg_max));
}

void Detect::bias_init() {
  NoGradGuard no_grad;
  for (size_t i = 0; i < box_.size(); ++i) {
    static_cast<Conv2d&>((*box_[i])[2]).bias.fill_(1.0);
    const double s = stride[i];
    static_cast<Conv2d&>((*cls_[i])[2]).bias.fill_(std::log(5.0 / double(nc) / ((640.0 / s) * (640.0 / s))));
  }
}

Detect::Output Detect::forward_impl(const std::vector<Tensor>& xs) {
  if (xs.size() != box_.size())
    shape_error("Detect", "expected " + std::to_string(box_.size()) + " inputs, got " + std::to_string(xs.size()));
  Output out;
  for (size_t i = 0; i < xs.size(); ++i) {
    Tensor b, c;
    {
      // cv2 and cv3 are ModuleLists, walked here: their scope, then the level's Sequential.
      const ModuleScope in_cv2 = cv2->enter_scope();
      b = box_[i]->forward(xs[i]);
    }
    {
      const ModuleScope in_cv3 = cv3->enter_scope();
      c = cls_[i]->forward(xs[i]);
    }
    out.maps.push_back(concat({b, c}, 1));
  }
  if (!is_training()) out.y = decode(out.maps);
  return out;
}

std::vector<int> Detect::emit(frozen::Builder& b, const std::vector<int>& xs) const {
  if (xs.size() != box_.size())
    shape_error("Detect", "expected " + std::to_string(box_.size()) + " inputs, got " + std::to_string(xs.size()));
  std::vector<int> maps;
  for (size_t i = 0; i < xs.size(); ++i) {
    int box = 0, cls = 0;
    {
      const frozen::Builder::Scope in_cv2 = b.enter(cv2->name());
      box = b.emit(*box_[i], xs[i]);
    }
    {
      const frozen::Builder::Scope in_cv3 = b.enter(cv3->name());
      cls = b.emit(*cls_[i], xs[i]);
    }
    maps.push_back(b.add(frozen::Concat{}, {box, cls}, "cat" + std::to_string(i)));
  }
  return maps;
}

Tensor Detect::decode(const std::vector<Tensor>& maps) {
  const int64_t B = maps[0].size(0);
  std::vector<std::array<int64_t, 2>> hw;
  std::vector<Tensor> flat;
  for (const Tensor& m : maps) {
    hw.push_back({m.size(2), m.size(3)});
    flat.push_back(reshape(m, {B, no, m.size(2) * m.size(3)}));
  }
  const DType dt = maps[0].dtype();
  if (hw != anchor_hw_ || !anchor_points_.defined() || anchor_points_.dtype() != dt) {
    const Anchors a = make_anchors(hw, stride);
    std::vector<double> pts(a.x.begin(), a.x.end());
    pts.insert(pts.end(), a.y.begin(), a.y.end());
    anchor_points_ = Tensor::from_vector(pts, {1, 2, a.size()}, dt);
    anchor_strides_ = Tensor::from_vector(std::vector<double>(a.stride.begin(), a.stride.end()), {1, 1, a.size()}, dt);
    anchor_hw_ = hw;
  }
  Tensor x = concat(flat, 2);  // [B, no, A]
  std::vector<Tensor> parts = split(x, {4 * reg_max, nc}, 1);
  Tensor d = dfl->forward(parts[0]);  // [B, 4, A] (l, t, r, b) in grid units
  Tensor lt = narrow(d, 1, 0, 2), rb = narrow(d, 1, 2, 2);
  Tensor x1y1 = sub(anchor_points_, lt), x2y2 = add(anchor_points_, rb);
  Tensor cxy = mul_scalar(add(x1y1, x2y2), 0.5), wh = sub(x2y2, x1y1);
  Tensor dbox = mul(concat({cxy, wh}, 1), anchor_strides_);
  return concat({dbox, sigmoid(parts[1])}, 1);
}

}  // namespace auxft::nn
