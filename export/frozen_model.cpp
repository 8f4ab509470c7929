// Frozen graph builder and interpreter (see frozen_model.h).
#include "export/frozen_model.h"

#include <stdexcept>

#include "core/autograd/grad_mode.h"
#include "nn/yolo/postprocess.h"

namespace auxft::exporting {
namespace {

class Builder {
 public:
  explicit Builder(const nn::NamedTensors& sd) {
    for (const auto& [k, t] : sd) t_[k] = t;
  }
  bool has(const std::string& k) const { return t_.count(k) != 0; }
  const Tensor& get(const std::string& k) const {
    auto it = t_.find(k);
    if (it == t_.end()) throw std::runtime_error("frozen graph: missing tensor " + k);
    return it->second;
  }
  int value() { return g.num_values++; }
  int push(Node n) {
    n.out = value();
    g.nodes.push_back(std::move(n));
    return g.nodes.back().out;
  }
  // A folded ultralytics Conv block (conv.weight + conv.bias, SiLU).
  int conv(const std::string& p, int x, int64_t stride = 1) {
    Node n;
    n.op = NodeOp::conv;
    n.in = {x};
    n.name = p;
    n.weight = get(p + ".conv.weight");
    n.bias = get(p + ".conv.bias");
    n.stride = stride;
    n.pad = n.weight.size(2) / 2;
    n.act = Act::silu;
    return push(std::move(n));
  }
  int plain_conv(const std::string& p, int x, bool with_bias, Act act) {
    Node n;
    n.op = NodeOp::conv;
    n.in = {x};
    n.name = p;
    n.weight = get(p + ".weight");
    if (with_bias) n.bias = get(p + ".bias");
    n.pad = n.weight.size(2) / 2;
    n.act = act;
    return push(std::move(n));
  }
  int op(NodeOp o, std::vector<int> in, const std::string& name) {
    Node n;
    n.op = o;
    n.in = std::move(in);
    n.name = name;
    return push(std::move(n));
  }
  int slice(int x, int64_t c0, int64_t len, const std::string& name) {
    Node n;
    n.op = NodeOp::slice;
    n.in = {x};
    n.c0 = c0;
    n.len = len;
    n.name = name;
    return push(std::move(n));
  }
  int c2f(const std::string& p, int x, bool shortcut) {
    const int y = conv(p + ".cv1", x);
    const int64_t c = get(p + ".cv1.conv.weight").size(0) / 2;
    std::vector<int> ys{slice(y, 0, c, p + ".split0"), slice(y, c, c, p + ".split1")};
    for (int j = 0; has(p + ".m." + std::to_string(j) + ".cv1.conv.weight"); ++j) {
      const std::string m = p + ".m." + std::to_string(j);
      int b = conv(m + ".cv2", conv(m + ".cv1", ys.back()));
      if (shortcut) b = op(NodeOp::add, {ys.back(), b}, m + ".add");
      ys.push_back(b);
    }
    return conv(p + ".cv2", op(NodeOp::concat, ys, p + ".cat"));
  }
  int sppf(const std::string& p, int x) {
    const int a = conv(p + ".cv1", x);
    auto pool = [&](int v) {
      Node n;
      n.op = NodeOp::maxpool;
      n.in = {v};
      n.k = 5;
      n.name = p + ".m";
      return push(std::move(n));
    };
    const int y1 = pool(a), y2 = pool(y1), y3 = pool(y2);
    return conv(p + ".cv2", op(NodeOp::concat, {a, y1, y2, y3}, p + ".cat"));
  }
  int up(int x, const std::string& name) {
    Node n;
    n.op = NodeOp::upsample;
    n.in = {x};
    n.k = 2;
    n.name = name;
    return push(std::move(n));
  }
  FrozenGraph g;

 private:
  std::map<std::string, Tensor> t_;
};

}  // namespace

int64_t FrozenGraph::num_parameters() const {
  int64_t n = 0;
  for (const Node& x : nodes) n += (x.weight.defined() ? x.weight.numel() : 0) + (x.bias.defined() ? x.bias.numel() : 0);
  return n;
}

FrozenGraph build_frozen_graph(const nn::NamedTensors& folded, int64_t nc, nn::ResampleRule resample,
                               int64_t oracle_patch) {
  Builder b(folded);
  b.g.nc = nc;
  b.g.oracle_patch = oracle_patch;
  b.g.input = b.value();
  auto L = [](int i) { return "model." + std::to_string(i); };
  const int x0 = b.conv(L(0), b.g.input, 2), x1 = b.conv(L(1), x0, 2), x2 = b.c2f(L(2), x1, true);
  const int x3 = b.conv(L(3), x2, 2), x4 = b.c2f(L(4), x3, true);
  const int x5 = b.conv(L(5), x4, 2), x6 = b.c2f(L(6), x5, true);
  const int x7 = b.conv(L(7), x6, 2), x8 = b.c2f(L(8), x7, true), x9 = b.sppf(L(9), x8);
  const int x11 = b.op(NodeOp::concat, {b.up(x9, L(10)), x6}, L(11)), x12 = b.c2f(L(12), x11, false);
  const int x14 = b.op(NodeOp::concat, {b.up(x12, L(13)), x4}, L(14)), p3 = b.c2f(L(15), x14, false);
  const int x17 = b.op(NodeOp::concat, {b.conv(L(16), p3, 2), x12}, L(17)), p4 = b.c2f(L(18), x17, false);
  const int x20 = b.op(NodeOp::concat, {b.conv(L(19), p4, 2), x9}, L(20)), p5 = b.c2f(L(21), x20, false);
  b.g.feats = {p3, p4, p5};
  const std::array<int, 3> lv{p3, p4, p5};
  for (int i = 0; i < 3; ++i) {
    const std::string d = "model.22", s = std::to_string(i);
    const int box = b.plain_conv(d + ".cv2." + s + ".2", b.conv(d + ".cv2." + s + ".1", b.conv(d + ".cv2." + s + ".0", lv[i])),
                                 true, Act::none);
    const int cls = b.plain_conv(d + ".cv3." + s + ".2", b.conv(d + ".cv3." + s + ".1", b.conv(d + ".cv3." + s + ".0", lv[i])),
                                 true, Act::none);
    b.g.maps[i] = b.op(NodeOp::concat, {box, cls}, d + ".cat" + s);
    if (i == 0) b.g.reg_max = b.get(d + ".cv2.0.2.weight").size(0) / 4;
  }
  // Translator: R1 = S(C(P5)) + S(C(P4)) + S(C(P3)), in the reference's order.
  if (b.has("fmap1.weight") || b.has("fmap11.weight")) {
    const bool nonlinear = b.has("fmap11.weight");
    std::array<int, 3> lev{};
    for (int l = 2; l >= 0; --l) {
      const std::string idx = std::to_string(l + 1);
      int c = nonlinear ? b.plain_conv("fmap2" + idx, b.plain_conv("fmap1" + idx, lv[l], false, Act::relu), false, Act::none)
                        : b.plain_conv("fmap" + idx, lv[l], false, Act::none);
      Node n;
      n.op = NodeOp::resample;
      n.in = {c};
      n.name = "resample" + idx;
      // The mode depends only on the level for the reference rule; the paper
      // rule is resolved at run time from the sizes (k = level marks it).
      const nn::Resampling rs = nn::resampling_for(resample, l, 1, 1);
      n.mode = rs.mode;
      n.align_corners = rs.align_corners;
      n.k = resample == nn::ResampleRule::paper ? l + 1 : 0;
      lev[l] = b.push(std::move(n));
    }
    const int r2 = b.op(NodeOp::add, {lev[2], lev[1]}, "R2");
    b.g.r1 = b.op(NodeOp::add, {r2, lev[0]}, "R1");
  }
  // Liveness: the last node reading each value; outputs are never dropped.
  FrozenGraph g = std::move(b.g);
  g.last_use.assign(static_cast<size_t>(g.num_values), -1);
  for (size_t i = 0; i < g.nodes.size(); ++i)
    for (int v : g.nodes[i].in) g.last_use[static_cast<size_t>(v)] = static_cast<int>(i);
  for (int v : {g.feats[0], g.feats[1], g.feats[2], g.maps[0], g.maps[1], g.maps[2], g.r1})
    if (v >= 0) g.last_use[static_cast<size_t>(v)] = static_cast<int>(g.nodes.size());
  return g;
}

FrozenOutput FrozenModel::run(const Tensor& x, bool with_r1) {
  if (x.dim() != 4 || x.size(0) != 1 || x.size(1) != 3 || x.size(2) % 32 || x.size(3) % 32)
    throw std::invalid_argument("frozen model: expected [1, 3, H, W] with H, W multiples of 32, got " + shape_str(x.shape()));
  NoGradGuard ng;
  values_.assign(static_cast<size_t>(g_.num_values), Tensor());
  values_[static_cast<size_t>(g_.input)] = x.is_contiguous() ? x : x.contiguous_copy();
  const std::array<int64_t, 2> grid{x.size(2) / g_.oracle_patch, x.size(3) / g_.oracle_patch};
  // The Translator nodes come after the Detect head; stop there without R1.
  const bool want_r1 = with_r1 && g_.r1 >= 0;
  for (size_t i = 0; i < g_.nodes.size(); ++i) {
    const Node& n = g_.nodes[i];
    if (!want_r1 && n.out > g_.maps[2]) break;
    auto in = [&](size_t k) -> const Tensor& { return values_[static_cast<size_t>(n.in[k])]; };
    Tensor y;
    switch (n.op) {
      case NodeOp::conv: {
        Conv2dParams p;
        p.stride = {n.stride, n.stride};
        p.padding = {n.pad, n.pad};
        y = conv2d(in(0), n.weight, n.bias, p);
        if (n.act == Act::silu) y = silu(y);
        if (n.act == Act::relu) y = relu(y);
        break;
      }
      case NodeOp::maxpool: {
        Pool2dParams p;
        p.kernel = {n.k, n.k};
        p.stride = {1, 1};
        p.padding = {n.k / 2, n.k / 2};
        y = max_pool2d(in(0), p);
        break;
      }
      case NodeOp::upsample: y = upsample_nearest2d(in(0), n.k); break;
      case NodeOp::concat: {
        std::vector<Tensor> xs;
        for (size_t k = 0; k < n.in.size(); ++k) xs.push_back(in(k));
        y = concat(xs, 1);
        break;
      }
      case NodeOp::slice: y = contiguous(narrow(in(0), 1, n.c0, n.len)); break;
      case NodeOp::add: y = add(in(0), in(1)); break;
      case NodeOp::resample: {
        const Tensor& c = in(0);
        InterpMode mode = n.mode;
        bool ac = n.align_corners;
        if (n.k > 0) {  // paper rule: from the sizes
          const nn::Resampling rs = nn::resampling_for(nn::ResampleRule::paper, static_cast<int>(n.k - 1), c.size(2), grid[0]);
          mode = rs.mode;
          ac = rs.align_corners;
        }
        y = c.size(2) == grid[0] && c.size(3) == grid[1] ? c : interpolate(c, grid, mode, ac);
        break;
      }
    }
    values_[static_cast<size_t>(n.out)] = y;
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
