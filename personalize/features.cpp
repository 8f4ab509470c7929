// Feature extraction for personalization (see features.h).
#include "personalize/features.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "core/autograd/grad_mode.h"

namespace auxft::personalize {

FeatureKind parse_feature_kind(const std::string& s) {
  if (s == "auxft") return FeatureKind::auxft;
  if (s == "last") return FeatureKind::last;
  if (s == "concat") return FeatureKind::concat;
  if (s == "oracle-single") return FeatureKind::oracle_single;
  if (s == "oracle-multi") return FeatureKind::oracle_multi;
  throw std::invalid_argument("features '" + s + "': expected auxft, last, concat, oracle-single or oracle-multi");
}

std::string to_string(FeatureKind k) {
  switch (k) {
    case FeatureKind::auxft: return "auxft";
    case FeatureKind::last: return "last";
    case FeatureKind::concat: return "concat";
    case FeatureKind::oracle_single: return "oracle-single";
    case FeatureKind::oracle_multi: return "oracle-multi";
  }
  return "?";
}

bool needs_oracle(FeatureKind k) { return k == FeatureKind::oracle_single || k == FeatureKind::oracle_multi; }

FeatureExtractor::FeatureExtractor(exporting::Detector& model, const FeatureOptions& opt, oracle::Oracle* oracle)
    : model_(model), opt_(opt), oracle_(oracle) {
  if (needs_oracle(opt.kind) && !oracle)
    throw std::invalid_argument("features " + to_string(opt.kind) + ": needs an oracle (--oracle)");
  if (opt.kind == FeatureKind::auxft && !model.has_translator())
    throw std::invalid_argument("features auxft: " + model.path() + " has no Translator (fmap*) tensors");
  if (opt.kind == FeatureKind::last || opt.kind == FeatureKind::concat) model.require_features("features " + to_string(opt.kind));
  if (needs_oracle(opt.kind)) opt_.pool = PoolMode::mean;  // the reference's oracles always mean-pool
}

int64_t FeatureExtractor::dim() const {
  const auto ch = model_.feature_channels();
  int64_t d = 0;
  switch (opt_.kind) {
    case FeatureKind::auxft: d = model_.r1_channels(); break;
    case FeatureKind::last: d = ch[2]; break;
    case FeatureKind::concat: d = ch[0] + ch[1] + ch[2]; break;
    case FeatureKind::oracle_single:
    case FeatureKind::oracle_multi: return oracle_->info().channels;
  }
  return opt_.pool == PoolMode::mean_std ? 2 * d : d;
}

exporting::ImagePrediction FeatureExtractor::run(const exporting::NetworkInput& in, const nn::NmsOptions& nms) {
  const Tensor& x = in.x;
  if (x.dim() != 4 || x.size(0) != 1 || x.size(1) != 3 || x.dtype() != DType::f32)
    throw std::invalid_argument("features: expected a float32 [1, 3, S, S] image, got " + shape_str(x.shape()));
  NoGradGuard ng;
  exporting::NetworkInput input = in;
  if (!input.x.is_contiguous()) input.x = input.x.contiguous_copy();
  exporting::PipelineOptions po;
  po.nms = nms;
  po.keep_classes = opt_.keep_classes;  // --mask-extra
  po.with_r1 = opt_.kind == FeatureKind::auxft;
  exporting::ImagePrediction p = exporting::predict_input(model_, std::move(input), po);
  x_ = p.input.x;
  maps_.clear();
  auto keep = [&](const Tensor& t) { maps_.push_back(t.is_contiguous() ? t : t.contiguous_copy()); };
  switch (opt_.kind) {
    case FeatureKind::auxft: keep(p.out.r1); break;
    case FeatureKind::last: keep(p.out.feats[2]); break;
    case FeatureKind::concat:
      for (const Tensor& f : p.out.feats) keep(f);
      break;
    case FeatureKind::oracle_single: keep(oracle_->compute(x_)); break;
    case FeatureKind::oracle_multi: break;  // per box, in vector()
  }
  return p;
}

std::vector<float> FeatureExtractor::vector(PixelBox& box) {
  if (!x_.defined()) throw std::logic_error("features: vector() before run()");
  const int64_t H = x_.size(2), W = x_.size(3);
  if (opt_.kind != FeatureKind::oracle_multi) {
    std::vector<float> v;
    for (const Tensor& m : maps_) {
      const std::vector<float> part =
          ddfp(m.data<float>(), m.size(1), m.size(2), m.size(3), H, W, box, opt_.pool, opt_.exclusive_end);
      v.insert(v.end(), part.begin(), part.end());
    }
    return v;
  }
  // oracle-multi: floor/ceil in place, clamp >= 0, crop rows y0..y1 and
  // columns x0..x1 (inclusive, truncated at the image), nearest-resize.
  box.x0 = std::max(std::floor(box.x0), 0.0f);
  box.y0 = std::max(std::floor(box.y0), 0.0f);
  box.x1 = std::max(std::ceil(box.x1), 0.0f);
  box.y1 = std::max(std::ceil(box.y1), 0.0f);
  const int64_t x0 = std::min<int64_t>(static_cast<int64_t>(box.x0), W - 1);
  const int64_t y0 = std::min<int64_t>(static_cast<int64_t>(box.y0), H - 1);
  const int64_t x1 = std::clamp<int64_t>(static_cast<int64_t>(box.x1), x0, W - 1);
  const int64_t y1 = std::clamp<int64_t>(static_cast<int64_t>(box.y1), y0, H - 1);
  const int64_t ch = y1 - y0 + 1, cw = x1 - x0 + 1, S = opt_.crop_size;
  if (!crop_.defined()) crop_ = Tensor::empty({1, 3, S, S});
  const float* src = x_.data<float>();
  float* dst = crop_.data<float>();
  // torch nearest: src = min(floor(dst * (in / out)), in - 1), scale in float.
  const float sy = static_cast<float>(ch) / static_cast<float>(S), sx = static_cast<float>(cw) / static_cast<float>(S);
  std::vector<int64_t> col(static_cast<size_t>(S));
  for (int64_t j = 0; j < S; ++j)
    col[j] = x0 + std::min<int64_t>(static_cast<int64_t>(std::floor(static_cast<float>(j) * sx)), cw - 1);
  for (int64_t c = 0; c < 3; ++c)
    for (int64_t i = 0; i < S; ++i) {
      const int64_t r = y0 + std::min<int64_t>(static_cast<int64_t>(std::floor(static_cast<float>(i) * sy)), ch - 1);
      const float* srow = src + (c * H + r) * W;
      float* drow = dst + (c * S + i) * S;
      for (int64_t j = 0; j < S; ++j) drow[j] = srow[col[j]];
    }
  Tensor tokens;
  {
    NoGradGuard ng;
    tokens = oracle_->compute(crop_);
  }
  if (!tokens.is_contiguous()) tokens = tokens.contiguous_copy();
  const int64_t C = tokens.size(1), n = tokens.size(2) * tokens.size(3);
  std::vector<float> v(static_cast<size_t>(C));
  const float* t = tokens.data<float>();
  for (int64_t c = 0; c < C; ++c) {
    double s = 0;
    for (int64_t k = 0; k < n; ++k) s += t[c * n + k];
    v[c] = static_cast<float>(s / static_cast<double>(n));
  }
  return v;
}

}  // namespace auxft::personalize
