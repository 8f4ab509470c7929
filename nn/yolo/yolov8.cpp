// YOLOv8 model assembly (see nn/yolo/yolov8.h).
#include "nn/yolo/yolov8.h"

#include <cmath>
#include <stdexcept>

#include "core/autograd/grad_mode.h"
#include "core/autograd/tape.h"
#include "core/random.h"
#include "nn/frozen/builder.h"

namespace auxft::nn {

YoloV8Scale yolov8_scale(char letter) {
  switch (letter) {
    case 'n': return {'n', 0.33, 0.25, 1024};
    case 's': return {'s', 0.33, 0.50, 1024};
    case 'm': return {'m', 0.67, 0.75, 768};
    case 'l': return {'l', 1.00, 1.00, 512};
    case 'x': return {'x', 1.00, 1.25, 512};
    default: break;
  }
  throw std::invalid_argument(std::string("yolov8: unknown scale '") + letter + "' (expected n, s, m, l or x)");
}

int64_t yolov8_channels(int64_t c, const YoloV8Scale& s) {
  // make_divisible(min(c, max_channels) * width, 8): a ceiling to a multiple of 8.
  const double v = static_cast<double>(std::min(c, s.max_channels)) * s.width;
  return static_cast<int64_t>(std::ceil(v / 8.0)) * 8;
}

int64_t yolov8_repeats(int64_t n, const YoloV8Scale& s) {
  // Python round (ties to even) is nearbyint in the default rounding mode.
  return n > 1 ? std::max<int64_t>(static_cast<int64_t>(std::nearbyint(double(n) * s.depth)), 1) : n;
}

char yolov8_scale_for_stem(int64_t channels) {
  for (char s : {'n', 's', 'm', 'l', 'x'})
    if (yolov8_channels(64, yolov8_scale(s)) == channels) return s;
  return 0;
}

YoloV8::YoloV8(const YoloV8Options& opt) : opt_(opt) {
  const YoloV8Scale sc = yolov8_scale(opt.scale);
  auto C = [&](int64_t c) { return yolov8_channels(c, sc); };
  auto N = [&](int64_t n) { return yolov8_repeats(n, sc); };
  Generator gen_storage(opt.seed);
  Generator* gen = opt.init ? &gen_storage : nullptr;

  model_ = register_module("model", std::make_shared<ModuleList>());
  auto add = [&](auto m) {
    model_->push_back(m);
    return m;
  };
  // backbone
  l0_ = add(std::make_shared<Conv>(3, C(64), 3, 2, gen));
  l1_ = add(std::make_shared<Conv>(C(64), C(128), 3, 2, gen));
  l2_ = add(std::make_shared<C2f>(C(128), C(128), N(3), true, 0.5, gen));
  l3_ = add(std::make_shared<Conv>(C(128), C(256), 3, 2, gen));
  l4_ = add(std::make_shared<C2f>(C(256), C(256), N(6), true, 0.5, gen));
  l5_ = add(std::make_shared<Conv>(C(256), C(512), 3, 2, gen));
  l6_ = add(std::make_shared<C2f>(C(512), C(512), N(6), true, 0.5, gen));
  l7_ = add(std::make_shared<Conv>(C(512), C(1024), 3, 2, gen));
  l8_ = add(std::make_shared<C2f>(C(1024), C(1024), N(3), true, 0.5, gen));
  l9_ = add(std::make_shared<SPPF>(C(1024), C(1024), 5, gen));
  // head
  l10_ = add(std::make_shared<Upsample>(2));
  l11_ = add(std::make_shared<Concat>());
  l12_ = add(std::make_shared<C2f>(C(1024) + C(512), C(512), N(3), false, 0.5, gen));
  l13_ = add(std::make_shared<Upsample>(2));
  l14_ = add(std::make_shared<Concat>());
  l15_ = add(std::make_shared<C2f>(C(512) + C(256), C(256), N(3), false, 0.5, gen));
  l16_ = add(std::make_shared<Conv>(C(256), C(256), 3, 2, gen));
  l17_ = add(std::make_shared<Concat>());
  l18_ = add(std::make_shared<C2f>(C(256) + C(512), C(512), N(3), false, 0.5, gen));
  l19_ = add(std::make_shared<Conv>(C(512), C(512), 3, 2, gen));
  l20_ = add(std::make_shared<Concat>());
  l21_ = add(std::make_shared<C2f>(C(512) + C(1024), C(1024), N(3), false, 0.5, gen));
  l22_ = add(std::make_shared<Detect>(opt.nc, std::vector<int64_t>{C(256), C(512), C(1024)}, gen));

  if (opt.init) {
    l22_->bias_init();
    // ultralytics builds the model, probes the strides with one training-mode
    // forward of zeros (BN momentum still torch's 0.1, every activation 0),
    // and only then sets momentum 0.03. A fresh model therefore carries
    // running_var 0.9 and num_batches_tracked 1 in every BN; do the same so
    // that untrained models compare equal.
    NoGradGuard no_grad;
    for (auto& [path, m] : named_modules())
      if (auto* bn = dynamic_cast<BatchNorm2d*>(m)) {
        bn->running_var.fill_(0.9);
        bn->num_batches_tracked.fill_(1);
      }
  }
}

std::vector<int64_t> YoloV8::feature_channels() const {
  const YoloV8Scale sc = yolov8_scale(opt_.scale);
  return {yolov8_channels(256, sc), yolov8_channels(512, sc), yolov8_channels(1024, sc)};
}

YoloV8Output YoloV8::forward_impl(const Tensor& x) {
  if (x.dim() != 4 || x.size(1) != 3 || x.size(2) % 32 != 0 || x.size(3) % 32 != 0)
    shape_error("YoloV8", "input must be [B, 3, H, W] with H, W multiples of 32, got " + shape_str(x.shape()));
  const ModuleScope in_model = model_->enter_scope();  // the 23 layers are "model.0" ... "model.22"
  Tensor y = l1_->forward(l0_->forward(x));
  y = l3_->forward(l2_->forward(y));
  const Tensor p3 = l4_->forward(y);                      // 4
  const Tensor p4 = l6_->forward(l5_->forward(p3));       // 6
  const Tensor p5 = l9_->forward(l8_->forward(l7_->forward(p4)));  // 9
  const Tensor h12 = l12_->forward(l11_->forward({l10_->forward(p5), p4}));
  const Tensor o15 = l15_->forward(l14_->forward({l13_->forward(h12), p3}));
  const Tensor o18 = l18_->forward(l17_->forward({l16_->forward(o15), h12}));
  const Tensor o21 = l21_->forward(l20_->forward({l19_->forward(o18), p5}));
  Detect::Output d = l22_->forward({o15, o18, o21});
  return {{o15, o18, o21}, std::move(d.maps), std::move(d.y)};
}

// Line for line forward_impl (braced lists keep the node order left to right).
YoloV8Values YoloV8::emit(frozen::Builder& b, int x) const {
  const frozen::Builder::Scope in_model = b.enter(model_->name());
  int y = b.emit(*l1_, b.emit(*l0_, x));
  y = b.emit(*l3_, b.emit(*l2_, y));
  const int p3 = b.emit(*l4_, y);
  const int p4 = b.emit(*l6_, b.emit(*l5_, p3));
  const int p5 = b.emit(*l9_, b.emit(*l8_, b.emit(*l7_, p4)));
  const int h12 = b.emit(*l12_, b.emit(*l11_, std::vector<int>{b.emit(*l10_, p5), p4}));
  const int o15 = b.emit(*l15_, b.emit(*l14_, std::vector<int>{b.emit(*l13_, h12), p3}));
  const int o18 = b.emit(*l18_, b.emit(*l17_, std::vector<int>{b.emit(*l16_, o15), h12}));
  const int o21 = b.emit(*l21_, b.emit(*l20_, std::vector<int>{b.emit(*l19_, o18), p5}));
  return {{o15, o18, o21}, b.emit(*l22_, std::vector<int>{o15, o18, o21})};
}

}  // namespace auxft::nn
