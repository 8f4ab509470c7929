// The AuXFT Translator: maps the three YOLOv8 neck maps (P3, P4, P5, the
// Detect inputs) into the oracle's feature space on the oracle's grid.
//
//   D_C (channel differential), per level, no bias:
//     1x1 | 3x3 | 5x5   Conv2d C_l -> 384 (pad k/2)              keys fmap{1,2,3}.weight
//     3x3-nonlinear     Conv3x3 C_l -> 4 C_l, ReLU, Conv3x3 -> 384 keys fmap1{1,2,3}, fmap2{1,2,3}
//   D_S (spatial differential), parameter-free, every level to the grid:
//     reference (default): P3 area, P4 bilinear align_corners=True, P5 bicubic align_corners=True
//     paper: by rho = out/in with delta = 0.1: rho < 1-delta area, rho >= 1+delta bicubic,
//            else bilinear (align_corners=True for both)
//   Residual chain: R3 = S(C(P5)), R2 = R3 + S(C(P4)), R1 = R2 + S(C(P3)).
//
// Keys are the reference's (not prefixed with "model."), so its checkpoints
// load one to one. No hand-written backward: conv2d, relu, interpolate_* and
// add on the tape. Checked by tests/nn/translator_test.cpp.
#pragma once

#include <array>
#include <memory>
#include <string>
#include <vector>

#include "core/ops/ops.h"
#include "core/random.h"
#include "nn/layers.h"
#include "nn/module.h"

namespace auxft::nn {

enum class TranslatorVariant { k1x1, k3x3, k5x5, k3x3_nonlinear };
enum class ResampleRule { reference, paper };

TranslatorVariant parse_translator_variant(const std::string& s);  // "1x1", "3x3", "5x5", "3x3-nonlinear"
std::string to_string(TranslatorVariant v);
ResampleRule parse_resample_rule(const std::string& s);            // "reference", "paper"
std::string to_string(ResampleRule r);

struct TranslatorConfig {
  TranslatorVariant variant = TranslatorVariant::k3x3;
  ResampleRule resample = ResampleRule::reference;
  std::array<int64_t, 3> in_channels{64, 128, 256};  // P3, P4, P5
  int64_t oracle_dim = 384;
};

// How one level is resampled to the grid (exposed for tests and docs).
struct Resampling {
  InterpMode mode;
  bool align_corners;
};
Resampling resampling_for(ResampleRule rule, int level, int64_t in_size, int64_t out_size);

// forward(feats, grid): feats P3, P4, P5 [B, C_l, H_l, W_l]; grid: the
// oracle's (h, w). Returns {R1, R2, R3}, each [B, oracle_dim, h, w].
class Translator : public ForwardModule<std::array<Tensor, 3>(const std::vector<Tensor>&, std::array<int64_t, 2>)> {
 public:
  explicit Translator(const TranslatorConfig& cfg, Generator* gen = nullptr);
  const TranslatorConfig& config() const { return cfg_; }
  // R1 as frozen nodes over the values of P3, P4, P5 (the grid is the
  // frozen graph's: input size / oracle patch). Returns R1's value.
  int emit(frozen::Builder& b, const std::vector<int>& feats) const;

 private:
  std::array<Tensor, 3> forward_impl(const std::vector<Tensor>& feats, std::array<int64_t, 2> grid) override;
  Tensor channel_differential(int level, const Tensor& x);
  TranslatorConfig cfg_;
  std::array<std::shared_ptr<Conv2d>, 3> first_;   // fmap{1,2,3} or fmap1{1,2,3}
  std::array<std::shared_ptr<Conv2d>, 3> second_;  // fmap2{1,2,3} (non-linear variant only)
};

// The reference's reconstruction loss: MSE + L1, both mean-reduced over all elements.
Tensor reconstruction_loss(const Tensor& pred, const Tensor& target);

// ColMap: rgb = sigmoid(Conv1x1 384 -> 3)(O), O_hat = Conv1x1 3 -> 384 (rgb), no
// biases; keys colmap.fmap.weight, colmap.ifmap.weight. Trained with
// reconstruction_loss(O_hat, O) on the (gradient-free) oracle map; used only to
// colour feature maps for visualisation.
class ColMap : public Module {
 public:
  explicit ColMap(int64_t dim = 384, Generator* gen = nullptr);
  Tensor to_rgb(const Tensor& features);       // [B, 3, h, w] in (0, 1)
  Tensor reconstruct(const Tensor& features);  // [B, dim, h, w]
  std::shared_ptr<Conv2d> fmap, ifmap;
};

}  // namespace auxft::nn
