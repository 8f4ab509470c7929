// DINOv2 ViT-S/14 (`dinov2_vits14`), forward only: the oracle whose patch
// features AuXFT distils (facts: shared/spec/dinov2.md; mappings and usage:
// docs/oracle.md).
//
//   x (B,3,H,W), ImageNet-normalised, H and W multiples of 14
//   -> patch_embed (conv 14x14 stride 14) -> tokens (B, N, 384), N = (H/14)(W/14)
//   -> [cls ; tokens] + pos_embed (bicubic from 37x37 to the grid, scale factor
//      (g + 0.1)/37, as DINOv2 does) -> 12 pre-norm blocks
//        x += ls1.gamma * proj(MHSA(norm1(x)))      6 heads of 64, qkv bias
//        x += ls2.gamma * fc2(GELU(fc1(norm2(x))))  exact erf GELU
//   -> x_prenorm; x_norm = norm(x_prenorm)          LayerNorm eps 1e-6
//
// Contract:
//  - Never records on the tape (runs under NoGradGuard); the parameters are
//    frozen. Any float dtype the model holds (f32, or f64 after to(f64)) is
//    the compute dtype; the input must have it.
//  - Module and parameter names are the torch-hub state-dict names
//    ("blocks.3.attn.qkv.weight"), so save_weights / load_state_dict speak the
//    hub layout; load_dinov2_weights also accepts the Hugging Face names.
//  - Batched: qkv / proj / fc1 / fc2 are single GEMMs over all B*T tokens; the
//    attention runs per (image, head, block of query rows) on all threads.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "core/tensor.h"
#include "nn/layers.h"
#include "nn/module.h"

namespace auxft {
class Generator;
}

namespace auxft::nn {

struct DinoV2Config {
  int64_t embed_dim = 384;
  int64_t depth = 12;
  int64_t heads = 6;
  int64_t mlp_hidden = 1536;
  int64_t patch = 14;
  int64_t pos_grid = 37;          // the stored positional embedding covers 37x37 (518 px)
  double ln_eps = 1e-6;
  double interpolate_offset = 0.1;  // dinov2_vits14; the *_reg variants use 0
};

namespace dino {

// y = x W^T + b over the last dim; weight (out, in) as torch stores it.
class Linear : public Module {
 public:
  Linear(int64_t in, int64_t out);
  Tensor weight, bias;
};

class LayerNorm : public Module {
 public:
  explicit LayerNorm(int64_t d);
  Tensor weight, bias;
};

class LayerScale : public Module {
 public:
  explicit LayerScale(int64_t d);
  Tensor gamma;
};

// "proj": Conv2d(3 -> D, kernel = stride = patch, bias), weight (D,3,p,p).
class PatchEmbed : public Module {
 public:
  PatchEmbed(int64_t patch, int64_t dim, Generator* gen);
  std::shared_ptr<Conv2d> proj;
};

class Attention : public Module {
 public:
  explicit Attention(int64_t dim);
  std::shared_ptr<Linear> qkv, proj;
};

class Mlp : public Module {
 public:
  Mlp(int64_t dim, int64_t hidden);
  std::shared_ptr<Linear> fc1, fc2;
};

class Block : public Module {
 public:
  explicit Block(const DinoV2Config& cfg);
  std::shared_ptr<LayerNorm> norm1, norm2;
  std::shared_ptr<Attention> attn;
  std::shared_ptr<LayerScale> ls1, ls2;
  std::shared_ptr<Mlp> mlp;
};

}  // namespace dino

// What forward_features returns; the maps are (B, D, H/14, W/14) with token
// r*(W/14) + c at position (r, c), the cls vectors (B, D).
struct DinoV2Features {
  Tensor prenorm;      // x_prenorm patch tokens (AuXFT's distillation target)
  Tensor norm;         // x_norm_patchtokens (the evaluation oracles); undefined unless asked
  Tensor prenorm_cls;  // x_prenorm[:, 0]
  Tensor norm_cls;     // x_norm_clstoken; undefined unless asked
};

class DinoV2 : public Module {
 public:
  // gen == nullptr: parameters allocated but uninitialised (about to be
  // loaded); otherwise a seeded random init (benchmarks, tests).
  explicit DinoV2(const DinoV2Config& cfg = {}, Generator* gen = nullptr);

  // x (B,3,H,W) in the model's dtype, already normalised as the caller wants
  // (ImageNet mean/std for the training target). Throws std::invalid_argument
  // "dinov2: ..." naming the shape if H or W is not a multiple of the patch.
  DinoV2Features forward_features(const Tensor& x, bool with_norm = true) const;

  // The positional embedding for a gh x gw grid: (1 + gh*gw, D), cls row first.
  Tensor positional_embedding(int64_t gh, int64_t gw) const;

  const DinoV2Config& config() const { return cfg_; }

  // true: the fused attention (per-thread score tiles, never the whole
  // (B,6,T,T) matrix); false: composed from the ops (matmul, softmax), the
  // reference the fused path is tested against.
  bool fused_attention = true;

  Tensor cls_token;   // (1, 1, D)
  Tensor pos_embed;   // (1, 1 + 37*37, D)
  Tensor mask_token;  // (1, D), unused at inference
  std::shared_ptr<dino::PatchEmbed> patch_embed;
  std::shared_ptr<ModuleList> blocks;
  std::shared_ptr<dino::LayerNorm> norm;

 private:
  DinoV2Config cfg_;
  std::vector<std::shared_ptr<dino::Block>> block_list_;
};

// Weight naming conventions of DINOv2 checkpoints converted to safetensors.
enum class DinoWeightNames { torch_hub, hugging_face };
const char* dino_weight_names_str(DinoWeightNames n);

// Maps a state dict in either naming onto the torch-hub names (Hugging Face:
// "embeddings.*", "encoder.layer.{i}.*" with separate query/key/value, an
// optional "dinov2." prefix; see docs/oracle.md for the table). The
// classifier head of a Dinov2ForImageClassification export is dropped.
// Throws std::runtime_error naming the entry when a q/k/v triple is
// incomplete or shaped inconsistently.
NamedTensors dinov2_to_hub_names(const NamedTensors& entries, DinoWeightNames* detected = nullptr);

// Reads a safetensors file in either naming into m (strict: every hub entry
// must be present with its shape). Returns the naming found.
DinoWeightNames load_dinov2_weights(DinoV2& m, const std::string& path);

}  // namespace auxft::nn
