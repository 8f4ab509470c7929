#include "nn/translator.h"

#include <stdexcept>

#include "core/autograd/tape.h"
#include "nn/frozen/builder.h"

namespace auxft::nn {

TranslatorVariant parse_translator_variant(const std::string& s) {
  if (s == "1x1") return TranslatorVariant::k1x1;
  if (s == "3x3") return TranslatorVariant::k3x3;
  if (s == "5x5") return TranslatorVariant::k5x5;
  if (s == "3x3-nonlinear" || s == "fcn") return TranslatorVariant::k3x3_nonlinear;
  throw std::invalid_argument("translator: unknown variant '" + s + "' (want 1x1, 3x3, 5x5 or 3x3-nonlinear)");
}

std::string to_string(TranslatorVariant v) {
  switch (v) {
    case TranslatorVariant::k1x1: return "1x1";
    case TranslatorVariant::k3x3: return "3x3";
    case TranslatorVariant::k5x5: return "5x5";
    case TranslatorVariant::k3x3_nonlinear: return "3x3-nonlinear";
  }
  return "?";
}

ResampleRule parse_resample_rule(const std::string& s) {
  if (s == "reference") return ResampleRule::reference;
  if (s == "paper") return ResampleRule::paper;
  throw std::invalid_argument("translator: unknown resample rule '" + s + "' (want reference or paper)");
}

std::string to_string(ResampleRule r) { return r == ResampleRule::paper ? "paper" : "reference"; }

Resampling resampling_for(ResampleRule rule, int level, int64_t in_size, int64_t out_size) {
  if (rule == ResampleRule::reference) {
    // Hard-coded per level in the reference code, whatever the sizes.
    if (level == 0) return {InterpMode::area, false};
    if (level == 1) return {InterpMode::bilinear, true};
    return {InterpMode::bicubic, true};
  }
  const double rho = static_cast<double>(out_size) / static_cast<double>(in_size), delta = 0.1;
  if (rho < 1.0 - delta) return {InterpMode::area, false};
  if (rho >= 1.0 + delta) return {InterpMode::bicubic, true};
  return {InterpMode::bilinear, true};
}

Translator::Translator(const TranslatorConfig& cfg, Generator* gen) : cfg_(cfg) {
  const bool nonlinear = cfg.variant == TranslatorVariant::k3x3_nonlinear;
  const int64_t k = cfg.variant == TranslatorVariant::k1x1 ? 1 : cfg.variant == TranslatorVariant::k5x5 ? 5 : 3;
  for (int l = 0; l < 3; ++l) {
    const int64_t c = cfg.in_channels[l];
    const std::string idx = std::to_string(l + 1);
    if (nonlinear) {
      first_[l] = register_module("fmap1" + idx, std::make_shared<Conv2d>(c, 4 * c, 3, 1, 1, false, gen));
    } else {
      first_[l] = register_module("fmap" + idx, std::make_shared<Conv2d>(c, cfg.oracle_dim, k, 1, k / 2, false, gen));
    }
  }
  if (nonlinear)
    for (int l = 0; l < 3; ++l) {
      const int64_t c = cfg.in_channels[l];
      second_[l] = register_module("fmap2" + std::to_string(l + 1),
                                   std::make_shared<Conv2d>(4 * c, cfg.oracle_dim, 3, 1, 1, false, gen));
    }
}

Tensor Translator::channel_differential(int level, const Tensor& x) {
  Tensor y = first_[level]->forward(x);
  if (second_[level]) y = second_[level]->forward(relu(y));
  return y;
}

std::array<Tensor, 3> Translator::forward_impl(const std::vector<Tensor>& feats, std::array<int64_t, 2> grid) {
  if (feats.size() != 3) shape_error("translator", "expects 3 maps (P3, P4, P5), got " + std::to_string(feats.size()));
  for (int l = 0; l < 3; ++l)
    if (feats[l].dim() != 4 || feats[l].size(1) != cfg_.in_channels[l])
      shape_error("translator", "level " + std::to_string(l) + " must be [B, " + std::to_string(cfg_.in_channels[l]) +
                                    ", H, W], got " + shape_str(feats[l].shape()));
  std::array<Tensor, 3> level_out;
  for (int l = 0; l < 3; ++l) {
    Tensor c = channel_differential(l, feats[l]);
    const Resampling rs = resampling_for(cfg_.resample, l, feats[l].size(2), grid[0]);
    // Same size: every mode is the identity there.
    level_out[l] = c.size(2) == grid[0] && c.size(3) == grid[1] ? c : interpolate(c, grid, rs.mode, rs.align_corners);
  }
  Tensor r3 = level_out[2];
  Tensor r2 = add(r3, level_out[1]);
  Tensor r1 = add(r2, level_out[0]);
  return {r1, r2, r3};
}

int Translator::emit(frozen::Builder& b, const std::vector<int>& feats) const {
  if (feats.size() != 3) shape_error("translator", "expects 3 maps (P3, P4, P5), got " + std::to_string(feats.size()));
  // Levels P5, P4, P3 in this order: the node order exports have always had
  // (the ONNX initializer numbering follows it); the levels are independent.
  std::array<int, 3> level_out{};
  for (int l = 2; l >= 0; --l) {
    int c = 0;
    if (second_[l]) c = b.emit(*second_[l], b.emit(*first_[l], feats[l], frozen::Act::relu));
    else c = b.emit(*first_[l], feats[l]);
    level_out[l] = b.add(frozen::Resample{cfg_.resample, l}, {c}, "resample" + std::to_string(l + 1));
  }
  const int r2 = b.add(frozen::Add{}, {level_out[2], level_out[1]}, "R2");  // R3 + S(C(P4)), as forward
  return b.add(frozen::Add{}, {r2, level_out[0]}, "R1");
}

Tensor reconstruction_loss(const Tensor& pred, const Tensor& target) {
  return add(mse_loss(pred, target), l1_loss(pred, target));
}

ColMap::ColMap(int64_t dim, Generator* gen) {
  fmap = register_module("fmap", std::make_shared<Conv2d>(dim, 3, 1, 1, 0, false, gen));
  ifmap = register_module("ifmap", std::make_shared<Conv2d>(3, dim, 1, 1, 0, false, gen));
}

Tensor ColMap::to_rgb(const Tensor& features) { return sigmoid(fmap->forward(features)); }
Tensor ColMap::reconstruct(const Tensor& features) { return ifmap->forward(to_rgb(features)); }

}  // namespace auxft::nn
