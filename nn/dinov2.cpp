// DINOv2 ViT-S/14 forward (see nn/dinov2.h and shared/spec/dinov2.md).
//
// The activations live as one (B*T, D) matrix, T = 1 + N tokens per image, so
// every linear layer is one GEMM over the whole batch (core/kernels/gemm.h,
// with W used transposed in place: no weight copies). LayerNorm and GELU are
// the engine's ops; the residual x += gamma * y is applied in place, which is
// safe because nothing here records on the tape.
//
// Attention, fused: per (image, head, block of kRowBlock query rows) one item
//   S = (q_blk k^T) * 64^-0.5       (rows x T) in a per-thread scratch
//   S = softmax over each row        (max-subtracted; vectorized exp, lane sums)
//   out_blk = S v                    (rows x 64), written at the head's columns
// so the (B, 6, T, T) score tensor (127.5 MB per image at 672) never exists and
// each score tile is reused from cache. Items write disjoint outputs, each
// reduced in a fixed order: results do not depend on the thread count split.
// attention_composed builds the same maths from matmul/softmax/permute ops;
// tests/nn/dinov2_parity_test.cpp checks the two agree.
#include "nn/dinov2.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <limits>
#include <vector>

#include "core/autograd/grad_mode.h"
#include "core/kernels/gemm.h"
#include "core/kernels/parallel.h"
#include "core/ops/interpolate_separable.h"
#include "core/ops/ops.h"
#include "core/random.h"

namespace auxft::nn {

namespace dino {

Linear::Linear(int64_t in, int64_t out) {
  weight = Tensor::empty({out, in});
  bias = Tensor::empty({out});
  register_parameter("weight", &weight, false);
  register_parameter("bias", &bias, false);
}

LayerNorm::LayerNorm(int64_t d) {
  weight = Tensor::ones({d});
  bias = Tensor::zeros({d});
  register_parameter("weight", &weight, false);
  register_parameter("bias", &bias, false);
}

LayerScale::LayerScale(int64_t d) {
  gamma = Tensor::ones({d});  // init_values = 1.0; the checkpoint holds the learned values
  register_parameter("gamma", &gamma, false);
}

PatchEmbed::PatchEmbed(int64_t patch, int64_t dim, Generator* gen) {
  proj = register_module("proj", std::make_shared<Conv2d>(3, dim, patch, patch, 0, true, gen));
  proj->freeze();
}

Attention::Attention(int64_t dim) {
  qkv = register_module("qkv", std::make_shared<Linear>(dim, 3 * dim));
  proj = register_module("proj", std::make_shared<Linear>(dim, dim));
}

Mlp::Mlp(int64_t dim, int64_t hidden) {
  fc1 = register_module("fc1", std::make_shared<Linear>(dim, hidden));
  fc2 = register_module("fc2", std::make_shared<Linear>(hidden, dim));
}

// Registration order = the torch module's attribute order, hence its state dict order.
Block::Block(const DinoV2Config& cfg) {
  norm1 = register_module("norm1", std::make_shared<LayerNorm>(cfg.embed_dim));
  attn = register_module("attn", std::make_shared<Attention>(cfg.embed_dim));
  ls1 = register_module("ls1", std::make_shared<LayerScale>(cfg.embed_dim));
  norm2 = register_module("norm2", std::make_shared<LayerNorm>(cfg.embed_dim));
  mlp = register_module("mlp", std::make_shared<Mlp>(cfg.embed_dim, cfg.mlp_hidden));
  ls2 = register_module("ls2", std::make_shared<LayerScale>(cfg.embed_dim));
}

}  // namespace dino

namespace {

constexpr const char* kOp = "dinov2";
constexpr int64_t kRowBlock = 64;  // query rows per attention item: a 64 x 2305 score tile is 590 KB

bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

// out (R, N) = x (R, K) * W^T + b, W (N, K) row-major as torch stores it.
Tensor linear(const Tensor& x, const dino::Linear& l) {
  const int64_t R = x.size(0), K = x.size(1), N = l.weight.size(0);
  Tensor out = Tensor::empty({R, N}, x.dtype());
  dispatch_float(kOp, x.dtype(), [&](auto tag) {
    using T = decltype(tag);
    T* o = out.data<T>();
    const T* b = l.bias.data<T>();
    parallel_for(R, N, [&](int64_t lo, int64_t hi) {
      for (int64_t r = lo; r < hi; ++r) std::copy(b, b + N, o + r * N);
    });
    gemm<T>(false, true, R, N, K, T(1), x.data<T>(), K, l.weight.data<T>(), K, T(1), o, N);
  });
  return out;
}

// x (R, D) += y (R, D) * gamma (D), in place.
void add_scaled_inplace(Tensor& x, const Tensor& y, const Tensor& gamma) {
  const int64_t R = x.size(0), D = x.size(1);
  dispatch_float(kOp, x.dtype(), [&](auto tag) {
    using T = decltype(tag);
    T* px = x.data<T>();
    const T* py = y.data<T>();
    const T* g = gamma.data<T>();
    parallel_for(R, D, [&](int64_t lo, int64_t hi) {
      for (int64_t r = lo; r < hi; ++r)
        for (int64_t d = 0; d < D; ++d) px[r * D + d] += g[d] * py[r * D + d];
    });
  });
}

// exp for the softmax of attention scores (x <= 0 after the max shift), as
// branch-free float code the compiler vectorizes (std::exp stays scalar):
// Cephes' expf, i.e. n = round(x / ln 2), r = x - n ln 2 in two parts, a
// degree-6 polynomial for e^r, times 2^n built in the exponent bits. n comes
// from the 1.5 * 2^23 rounding trick rather than a float -> int conversion,
// which would keep the loop scalar under the default -ftrapping-math.
// Max error 1.4 ulp on [-87, 0]; x < -87.3 gives exp(-87.3) ~ 1.2e-38 (no
// subnormals), which is 0 next to the row's max term 1. Double keeps std::exp.
inline float softmax_exp(float x) {
  x = x < -87.3f ? -87.3f : x;
  const float big = x * 1.44269504088896341f + 12582912.0f;
  const float n = big - 12582912.0f;
  const float r = x - n * 0.693359375f + n * 2.12194440e-4f;
  const float z = r * r;
  const float p =
      ((((((1.9875691500e-4f * r + 1.3981999507e-3f) * r + 8.3334519073e-3f) * r + 4.1665795894e-2f) * r +
         1.6666665459e-1f) * r + 5.0000001201e-1f) * z + r) + 1.0f;
  return p * std::bit_cast<float>((std::bit_cast<uint32_t>(big) - 0x4B400000u + 127u) << 23);
}
inline double softmax_exp(double x) { return std::exp(x); }

// In-place softmax of one row of n scores. Max and sum run in kLanes
// independent lanes (so they vectorize) combined in a fixed order: the result
// depends on nothing but the row.
template <typename T>
void softmax_row(T* s, int64_t n) {
  constexpr int64_t kLanes = 16;
  const int64_t body = n / kLanes * kLanes;
  T mx[kLanes];
  for (int64_t l = 0; l < kLanes; ++l) mx[l] = -std::numeric_limits<T>::infinity();
  for (int64_t j = 0; j < body; j += kLanes)
    for (int64_t l = 0; l < kLanes; ++l) mx[l] = std::max(mx[l], s[j + l]);
  T m = -std::numeric_limits<T>::infinity();
  for (int64_t l = 0; l < kLanes; ++l) m = std::max(m, mx[l]);
  for (int64_t j = body; j < n; ++j) m = std::max(m, s[j]);
  for (int64_t j = 0; j < n; ++j) s[j] = softmax_exp(s[j] - m);
  T acc[kLanes] = {};
  for (int64_t j = 0; j < body; j += kLanes)
    for (int64_t l = 0; l < kLanes; ++l) acc[l] += s[j + l];
  double sum = 0.0;
  for (int64_t l = 0; l < kLanes; ++l) sum += acc[l];
  for (int64_t j = body; j < n; ++j) sum += s[j];
  const T inv = static_cast<T>(1.0 / sum);
  for (int64_t j = 0; j < n; ++j) s[j] *= inv;
}

// qkv (B*T, 3*H*Dh) rows [q heads | k heads | v heads] -> out (B*T, H*Dh), heads concatenated.
template <typename T>
void attention_forward(T* out, const T* qkv, int64_t B, int64_t Tn, int64_t H, int64_t Dh) {
  const int64_t D = H * Dh, ld = 3 * D, blocks = (Tn + kRowBlock - 1) / kRowBlock;
  const T scale = static_cast<T>(1.0 / std::sqrt(static_cast<double>(Dh)));
  parallel_for(B * H * blocks, 2 * kRowBlock * Tn * Dh, [&](int64_t lo, int64_t hi) {
    std::vector<T> S(static_cast<size_t>(kRowBlock * Tn));
    for (int64_t item = lo; item < hi; ++item) {
      const int64_t b = item / (H * blocks), h = (item / blocks) % H, r0 = (item % blocks) * kRowBlock;
      const int64_t rows = std::min(kRowBlock, Tn - r0);
      const T* base = qkv + b * Tn * ld;
      const T* q = base + r0 * ld + h * Dh;
      const T* k = base + D + h * Dh;
      const T* v = base + 2 * D + h * Dh;
      gemm<T>(false, true, rows, Tn, Dh, scale, q, ld, k, ld, T(0), S.data(), Tn);
      for (int64_t r = 0; r < rows; ++r) softmax_row(S.data() + r * Tn, Tn);
      gemm<T>(false, false, rows, Dh, Tn, T(1), S.data(), Tn, v, ld, T(0), out + (b * Tn + r0) * D + h * Dh, D);
    }
  });
}

Tensor attention_fused(const Tensor& qkv, int64_t B, int64_t Tn, int64_t H) {
  const int64_t D = qkv.size(1) / 3;
  Tensor out = Tensor::empty({B * Tn, D}, qkv.dtype());
  dispatch_float(kOp, qkv.dtype(), [&](auto tag) {
    using T = decltype(tag);
    attention_forward<T>(out.data<T>(), qkv.data<T>(), B, Tn, H, D / H);
  });
  return out;
}

// The same attention from the engine's ops (reference path).
Tensor attention_composed(const Tensor& qkv, int64_t B, int64_t Tn, int64_t H) {
  const int64_t D = qkv.size(1) / 3, Dh = D / H;
  const Tensor q5 = reshape(qkv, {B, Tn, 3, H, Dh});
  auto part = [&](int64_t i) {  // (B, H, T, Dh)
    return reshape(contiguous(permute(narrow(q5, 2, i, 1), {2, 0, 3, 1, 4})), {B, H, Tn, Dh});
  };
  const Tensor q = part(0), k = part(1), v = part(2);
  const Tensor s = mul_scalar(matmul(q, transpose(k, -2, -1)), 1.0 / std::sqrt(static_cast<double>(Dh)));
  const Tensor o = matmul(softmax(s, -1), v);  // (B, H, T, Dh)
  return reshape(contiguous(permute(o, {0, 2, 1, 3})), {B * Tn, D});
}

// One pre-norm block on x (B*T, D), in place.
void run_block(const dino::Block& blk, Tensor& x, int64_t B, int64_t Tn, const DinoV2Config& cfg, bool fused) {
  Tensor h = layer_norm(x, blk.norm1->weight, blk.norm1->bias, cfg.ln_eps);
  Tensor qkv = linear(h, *blk.attn->qkv);
  h = Tensor();
  Tensor a = fused ? attention_fused(qkv, B, Tn, cfg.heads) : attention_composed(qkv, B, Tn, cfg.heads);
  qkv = Tensor();
  add_scaled_inplace(x, linear(a, *blk.attn->proj), blk.ls1->gamma);
  a = Tensor();
  h = layer_norm(x, blk.norm2->weight, blk.norm2->bias, cfg.ln_eps);
  Tensor u = gelu(linear(h, *blk.mlp->fc1));
  h = Tensor();
  add_scaled_inplace(x, linear(u, *blk.mlp->fc2), blk.ls2->gamma);
}

// (B, T, D) tokens -> patch map (B, D, gh, gw) and cls vectors (B, D).
Tensor patch_map(const Tensor& x3, int64_t gh, int64_t gw) {
  const int64_t B = x3.size(0), D = x3.size(2);
  return reshape(contiguous(permute(narrow(x3, 1, 1, gh * gw), {0, 2, 1})), {B, D, gh, gw});
}
Tensor cls_rows(const Tensor& x3) { return contiguous(reshape(narrow(x3, 1, 0, 1), {x3.size(0), x3.size(2)})); }

}  // namespace

DinoV2::DinoV2(const DinoV2Config& cfg, Generator* gen) : cfg_(cfg) {
  const int64_t D = cfg.embed_dim, N0 = cfg.pos_grid * cfg.pos_grid;
  if (D % cfg.heads != 0) shape_error(kOp, "embed_dim must be a multiple of heads");
  cls_token = Tensor::empty({1, 1, D});
  pos_embed = Tensor::empty({1, 1 + N0, D});
  mask_token = Tensor::zeros({1, D});
  register_parameter("cls_token", &cls_token, false);
  register_parameter("pos_embed", &pos_embed, false);
  register_parameter("mask_token", &mask_token, false);
  patch_embed = register_module("patch_embed", std::make_shared<dino::PatchEmbed>(cfg.patch, D, gen));
  blocks = register_module("blocks", std::make_shared<ModuleList>());
  for (int64_t i = 0; i < cfg.depth; ++i) {
    block_list_.push_back(std::make_shared<dino::Block>(cfg));
    blocks->push_back(block_list_.back());
  }
  norm = register_module("norm", std::make_shared<dino::LayerNorm>(D));
  freeze();
  eval();
  if (!gen) return;
  // A seeded stand-in for the checkpoint (benchmarks): linear weights
  // U(+-1/sqrt(fan_in)), zero linear biases, unit LayerScale and LayerNorm,
  // N(0, 0.02) tokens and positions. The patch conv keeps Conv2d's own init.
  for (auto& [name, t] : named_parameters()) {
    if (name.rfind("patch_embed.", 0) == 0 || name.find("norm") != std::string::npos || ends_with(name, ".gamma"))
      continue;
    if (t.dim() == 2 && name.rfind("blocks.", 0) == 0) {
      const double bound = 1.0 / std::sqrt(static_cast<double>(t.size(1)));
      t.copy_(Tensor::rand(t.shape(), *gen, -bound, bound));
    } else if (name.rfind("blocks.", 0) == 0) {
      t.zero_();
    } else {
      t.copy_(Tensor::randn(t.shape(), *gen) * 0.02);
    }
  }
}

Tensor DinoV2::positional_embedding(int64_t gh, int64_t gw) const {
  const int64_t D = cfg_.embed_dim, M = cfg_.pos_grid, N0 = M * M;
  const Tensor pos = reshape(pos_embed, {1 + N0, D});
  if (gh * gw == N0 && gh == gw) return pos;  // 518 x 518: the stored table as is
  const Tensor cls_pos = narrow(pos, 0, 0, 1);
  const Tensor grid = contiguous(permute(reshape(narrow(pos, 0, 1, N0), {1, M, M, D}), {0, 3, 1, 2}));
  Tensor g;
  if (cfg_.interpolate_offset != 0.0) {
    // Rows first (dinov2.md §4: the source's "w" is the height); the sampling
    // step is 1/scale, not M/g.
    const double sh = (static_cast<double>(gh) + cfg_.interpolate_offset) / static_cast<double>(M);
    const double sw = (static_cast<double>(gw) + cfg_.interpolate_offset) / static_cast<double>(M);
    g = interp::interpolate_bicubic_scale_factor(grid, {sh, sw}, false);
  } else {
    g = interpolate_bicubic(grid, {gh, gw}, false);
  }
  if (g.size(2) != gh || g.size(3) != gw)
    shape_error(kOp, "interpolated positional grid " + shape_str(g.shape()) + " does not match the patch grid " +
                         std::to_string(gh) + "x" + std::to_string(gw));
  const Tensor flat = reshape(contiguous(permute(g, {0, 2, 3, 1})), {gh * gw, D});
  return concat({cls_pos, flat}, 0);
}

DinoV2Features DinoV2::forward_features(const Tensor& x, bool with_norm) const {
  NoGradGuard no_grad;
  const int64_t p = cfg_.patch, D = cfg_.embed_dim;
  if (!x.defined() || x.dim() != 4 || x.size(1) != 3)
    shape_error(kOp, "expected an image batch (B,3,H,W); got " + (x.defined() ? shape_str(x.shape()) : "undefined"));
  if (x.size(2) % p != 0 || x.size(3) % p != 0 || x.size(2) == 0 || x.size(3) == 0)
    shape_error(kOp, "H and W must be positive multiples of the patch size " + std::to_string(p) + "; got " +
                         shape_str(x.shape()));
  if (x.dtype() != cls_token.dtype())
    shape_error(kOp, std::string("input dtype ") + dtype_name(x.dtype()) + " differs from the model's " +
                         dtype_name(cls_token.dtype()));
  const int64_t B = x.size(0), gh = x.size(2) / p, gw = x.size(3) / p, N = gh * gw, Tn = N + 1;

  const auto& proj = *patch_embed->proj;
  const Tensor pe = conv2d(x, proj.weight, proj.bias, proj.params);                  // (B, D, gh, gw)
  const Tensor tokens = permute(reshape(pe, {B, D, N}), {0, 2, 1});                   // (B, N, D)
  const Tensor cls = expand(cls_token, {B, 1, D});
  Tensor x3 = add(concat({cls, tokens}, 1), unsqueeze(positional_embedding(gh, gw), 0));  // (B, T, D), fresh
  Tensor x2 = reshape(x3, {B * Tn, D});
  for (const auto& blk : block_list_) run_block(*blk, x2, B, Tn, cfg_, fused_attention);

  DinoV2Features f;
  f.prenorm = patch_map(x3, gh, gw);
  f.prenorm_cls = cls_rows(x3);
  if (with_norm) {
    const Tensor n3 = reshape(layer_norm(x2, norm->weight, norm->bias, cfg_.ln_eps), {B, Tn, D});
    f.norm = patch_map(n3, gh, gw);
    f.norm_cls = cls_rows(n3);
  }
  return f;
}

}  // namespace auxft::nn
