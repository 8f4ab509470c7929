// Frozen graph from a folded state dict, and its interpreter (see frozen_model.h).
#include "export/frozen_model.h"

#include <map>
#include <optional>
#include <stdexcept>

#include "core/autograd/grad_mode.h"
#include "core/kernels/parallel.h"
#include "core/kernels/stable_sigmoid.h"
#include "nn/frozen/freeze.h"
#include "nn/yolo/postprocess.h"

namespace auxft::exporting {
namespace {

namespace fz = nn::frozen;

const Tensor* find(const nn::NamedTensors& t, const std::string& name) {
  for (const auto& [k, v] : t)
    if (k == name) return &v;
  return nullptr;
}

// The scale whose stem width model.0.conv.weight has.
char scale_of(const nn::NamedTensors& folded) {
  const Tensor* w = find(folded, "model.0.conv.weight");
  if (!w) throw std::runtime_error("frozen graph: missing tensor model.0.conv.weight");
  const char s = w->dim() == 4 ? nn::yolov8_scale_for_stem(w->size(0)) : 0;
  if (!s)
    throw std::runtime_error("frozen graph: model.0.conv.weight has shape " + shape_str(w->shape()) +
                             ", no YOLOv8 scale has that stem (16, 32, 48, 64 or 80 output channels)");
  return s;
}

// The Translator the fmap* tensors describe, if any: the non-linear variant
// has fmap1{1,2,3} and fmap2{1,2,3}, the others fmap{1,2,3} with kernel 1, 3 or 5.
std::optional<nn::TranslatorConfig> translator_of(const nn::NamedTensors& folded, const nn::YoloV8& yolo,
                                                  nn::ResampleRule resample) {
  const Tensor* nonlinear = find(folded, "fmap21.weight");
  const Tensor* linear = find(folded, "fmap1.weight");
  if (!nonlinear && !linear) return std::nullopt;
  const Tensor& w = nonlinear ? *nonlinear : *linear;
  if (w.dim() != 4)
    throw std::runtime_error("frozen graph: " + std::string(nonlinear ? "fmap21" : "fmap1") + ".weight has shape " +
                             shape_str(w.shape()) + ", expected [oracle_dim, C, k, k]");
  nn::TranslatorConfig tc;
  tc.variant = nn::TranslatorVariant::k3x3_nonlinear;
  if (!nonlinear) {
    const std::string kernel = std::to_string(w.size(2)) + "x" + std::to_string(w.size(3));
    if (kernel != "1x1" && kernel != "3x3" && kernel != "5x5")
      throw std::runtime_error("frozen graph: fmap1.weight has shape " + shape_str(w.shape()) +
                               ", a " + kernel + " kernel (the Translator's are 1x1, 3x3 or 5x5)");
    tc.variant = nn::parse_translator_variant(kernel);
  }
  tc.resample = resample;
  tc.oracle_dim = w.size(0);
  const auto ch = yolo.feature_channels();
  tc.in_channels = {ch[0], ch[1], ch[2]};
  return tc;
}

// y = silu(y) over the conv's fresh output, in place: the silu op's expression
// (x * stable_sigmoid(x)), so values are bitwise silu(y)'s, but one pass over
// one buffer instead of a second activation-sized buffer to allocate, write
// and then free (measured in docs/performance.md, "frozen runtime").
template <typename T>
void silu_range(T* __restrict p, int64_t lo, int64_t hi) {
  for (int64_t i = lo; i < hi; ++i) p[i] = p[i] * stable_sigmoid(p[i]);
}

void silu_in_place(Tensor& y) {
  dispatch_float("frozen silu", y.dtype(), [&](auto tag) {
    using T = decltype(tag);
    T* p = y.data<T>();
    parallel_for(y.numel(), 8, [&](int64_t lo, int64_t hi) { silu_range(p, lo, hi); });
  });
}

// One node's computation; inputs in node order, grid = the R1 grid.
struct Eval {
  const std::vector<const Tensor*>& in;
  std::array<int64_t, 2> grid;

  Tensor operator()(const fz::Conv& n) const {
    Conv2dParams p;
    p.stride = {n.stride, n.stride};
    p.padding = {n.pad, n.pad};
    Tensor y = conv2d(*in[0], n.weight, n.bias, p);  // the bias is added inside the conv
    if (n.act == fz::Act::silu) silu_in_place(y);
    if (n.act == fz::Act::relu) y = relu(y);
    return y;
  }
  Tensor operator()(const fz::MaxPool& n) const {
    Pool2dParams p;
    p.kernel = {n.k, n.k};
    p.stride = {1, 1};
    p.padding = {n.k / 2, n.k / 2};
    return max_pool2d(*in[0], p);
  }
  Tensor operator()(const fz::Upsample& n) const { return upsample_nearest2d(*in[0], n.scale); }
  Tensor operator()(const fz::Concat&) const {
    std::vector<Tensor> xs;
    for (const Tensor* t : in) xs.push_back(*t);
    return concat(xs, 1);
  }
  Tensor operator()(const fz::Slice& n) const { return contiguous(narrow(*in[0], 1, n.c0, n.len)); }
  Tensor operator()(const fz::Add&) const { return add(*in[0], *in[1]); }
  Tensor operator()(const fz::Resample& n) const {
    const Tensor& c = *in[0];
    if (c.size(2) == grid[0] && c.size(3) == grid[1]) return c;  // every mode is the identity there
    const nn::Resampling rs = nn::resampling_for(n.rule, n.level, c.size(2), grid[0]);
    return interpolate(c, grid, rs.mode, rs.align_corners);
  }
};

}  // namespace

FrozenGraph build_frozen_graph(const nn::NamedTensors& folded, int64_t nc, nn::ResampleRule resample,
                               int64_t oracle_patch) {
  nn::YoloV8Options yo;
  yo.scale = scale_of(folded);
  yo.nc = nc;
  yo.init = false;  // shapes only: the weights come from `folded`
  const nn::YoloV8 yolo(yo);
  const std::optional<nn::TranslatorConfig> tc = translator_of(folded, yolo, resample);
  std::optional<nn::Translator> tr;
  if (tc) tr.emplace(*tc);
  return fz::freeze(yolo, tr ? &*tr : nullptr, folded, oracle_patch);
}

FrozenOutput FrozenModel::run(const Tensor& x, bool with_r1) {
  if (x.dim() != 4 || x.size(0) != 1 || x.size(1) != 3 || x.size(2) % 32 || x.size(3) % 32)
    throw std::invalid_argument("frozen model: expected [1, 3, H, W] with H, W multiples of 32, got " + shape_str(x.shape()));
  NoGradGuard ng;
  values_.assign(static_cast<size_t>(g_.num_values), Tensor());
  values_[static_cast<size_t>(g_.input)] = x.is_contiguous() ? x : x.contiguous_copy();
  const std::array<int64_t, 2> grid{x.size(2) / g_.oracle_patch, x.size(3) / g_.oracle_patch};
  // The Translator's nodes come after the detector's; stop there without R1.
  const bool want_r1 = with_r1 && g_.has_translator();
  const size_t end = want_r1 ? g_.nodes.size() : g_.detector_nodes;
  std::vector<const Tensor*> in;
  for (size_t i = 0; i < end; ++i) {
    const Node& n = g_.nodes[i];
    in.clear();
    for (int v : n.in) in.push_back(&values_[static_cast<size_t>(v)]);
    Tensor y = std::visit(Eval{in, grid}, n.op);
    values_[static_cast<size_t>(n.out)] = std::move(y);
    // Drop inputs at their last use so the allocator can hand the blocks back.
    for (int v : n.in)
      if (g_.last_use[static_cast<size_t>(v)] == static_cast<int>(i) && v != g_.input) values_[static_cast<size_t>(v)] = Tensor();
  }
  FrozenOutput out;
  for (int v : g_.feats) out.feats.push_back(values_[static_cast<size_t>(v)]);
  for (int v : g_.maps) out.maps.push_back(values_[static_cast<size_t>(v)]);
  if (want_r1) out.r1 = values_[static_cast<size_t>(g_.r1)];
  out.y = nn::decode_raw_maps(out.maps, g_.nc, g_.strides, g_.reg_max);
  values_.assign(values_.size(), Tensor());
  return out;
}

}  // namespace auxft::exporting
