// ONNX writer (see onnx_writer.h). Field numbers are those of onnx.proto
// (proto2): ModelProto{ir_version 1, producer_name 2, graph 7, opset_import 8,
// metadata_props 14}, GraphProto{node 1, name 2, initializer 5, input 11,
// output 12}, NodeProto{input 1, output 2, name 3, op_type 4, attribute 5},
// AttributeProto{name 1, f 2, i 3, ints 8, type 20}, TensorProto{dims 1,
// data_type 2, name 8, raw_data 9}, ValueInfoProto{name 1, type 2},
// TypeProto{tensor_type 1}, TypeProto.Tensor{elem_type 1, shape 2},
// TensorShapeProto{dim 1}, Dimension{dim_value 1}.
#include "export/onnx_writer.h"

#include <cstring>
#include <fstream>
#include <stdexcept>

#include "core/autograd/grad_mode.h"
#include "nn/yolo/postprocess.h"
#include "util/atomic_file.h"

namespace auxft::exporting {
namespace {

// ---- protobuf wire format -------------------------------------------------
struct Pb {
  std::string b;
  void varint(uint64_t v) {
    while (v >= 0x80) {
      b.push_back(static_cast<char>((v & 0x7f) | 0x80));
      v >>= 7;
    }
    b.push_back(static_cast<char>(v));
  }
  void key(int field, int wire) { varint(static_cast<uint64_t>(field) << 3 | static_cast<uint64_t>(wire)); }
  void i64(int field, int64_t v) {
    key(field, 0);
    varint(static_cast<uint64_t>(v));
  }
  void bytes(int field, const std::string& s) {
    key(field, 2);
    varint(s.size());
    b += s;
  }
  void msg(int field, const Pb& m) { bytes(field, m.b); }
  void f32(int field, float v) {
    key(field, 5);
    char c[4];
    std::memcpy(c, &v, 4);
    b.append(c, 4);
  }
};

constexpr int kFloat = 1, kInt64 = 7;

struct Attr {
  std::string name;
  enum { INT, INTS, FLOAT, STRING } kind;
  int64_t i = 0;
  std::vector<int64_t> ints;
  float f = 0;
  std::string s;
};
Attr ai(const std::string& n, int64_t v) { return {n, Attr::INT, v, {}, 0, {}}; }
Attr aints(const std::string& n, std::vector<int64_t> v) { return {n, Attr::INTS, 0, std::move(v), 0, {}}; }
Attr astr(const std::string& n, const std::string& v) { return {n, Attr::STRING, 0, {}, 0, v}; }

class OnnxGraph {
 public:
  std::string node(const std::string& op, const std::vector<std::string>& in, const std::vector<Attr>& attrs = {},
                   std::string out = "") {
    if (out.empty()) out = op + "_" + std::to_string(counter_++);
    Pb n;
    for (const auto& i : in) n.bytes(1, i);
    n.bytes(2, out);
    n.bytes(3, out);
    n.bytes(4, op);
    for (const Attr& a : attrs) {
      Pb p;
      p.bytes(1, a.name);
      if (a.kind == Attr::INT) {
        p.i64(3, a.i);
        p.i64(20, 2);
      } else if (a.kind == Attr::INTS) {
        for (int64_t v : a.ints) p.i64(8, v);
        p.i64(20, 7);
      } else if (a.kind == Attr::STRING) {
        p.bytes(4, a.s);
        p.i64(20, 3);
      } else {
        p.f32(2, a.f);
        p.i64(20, 1);
      }
      n.msg(5, p);
    }
    graph_.msg(1, n);
    return out;
  }
  std::string init_f32(const std::string& name, const Shape& shape, const float* data) {
    Pb t;
    int64_t n = 1;
    for (int64_t d : shape) {
      t.i64(1, d);
      n *= d;
    }
    t.i64(2, kFloat);
    t.bytes(8, name);
    t.bytes(9, n > 0 ? std::string(reinterpret_cast<const char*>(data), static_cast<size_t>(n) * 4) : std::string());
    inits_.msg(5, t);
    return name;
  }
  std::string init_tensor(const std::string& name, const Tensor& x) {
    const Tensor c = x.dtype() == DType::f32 && x.is_contiguous() ? x : x.to(DType::f32).contiguous_copy();
    return init_f32(name, c.shape(), c.data<float>());
  }
  std::string init_i64(const std::vector<int64_t>& v) {
    const std::string name = "const_i64_" + std::to_string(counter_++);
    Pb t;
    t.i64(1, static_cast<int64_t>(v.size()));
    t.i64(2, kInt64);
    t.bytes(8, name);
    t.bytes(9, std::string(reinterpret_cast<const char*>(v.data()), v.size() * 8));
    inits_.msg(5, t);
    return name;
  }
  std::string const_f32(const Shape& shape, const std::vector<float>& v) {
    return init_f32("const_f32_" + std::to_string(counter_++), shape, v.data());
  }
  void io(int field, const std::string& name, const Shape& shape) {
    Pb dims;
    for (int64_t d : shape) {
      Pb dim;
      dim.i64(1, d);
      dims.msg(1, dim);
    }
    Pb tt;
    tt.i64(1, kFloat);
    tt.msg(2, dims);
    Pb type;
    type.msg(1, tt);
    Pb vi;
    vi.bytes(1, name);
    vi.msg(2, type);
    (field == 11 ? inputs_ : outputs_).msg(field, vi);
  }
  std::string serialise(const std::map<std::string, std::string>& meta) const {
    Pb g;
    g.b = graph_.b;
    g.bytes(2, "auxft");
    g.b += inits_.b + inputs_.b + outputs_.b;
    Pb m;
    m.i64(1, 7);  // IR version 7
    m.bytes(2, "auxft");
    m.msg(7, g);
    Pb opset;
    opset.bytes(1, "");
    opset.i64(2, 13);
    m.msg(8, opset);
    for (const auto& [k, v] : meta) {
      Pb e;
      e.bytes(1, k);
      e.bytes(2, v);
      m.msg(14, e);
    }
    return m.b;
  }

 private:
  Pb graph_, inits_, inputs_, outputs_;
  int counter_ = 0;
};

// Resampling matrix A (out, in) with y = A x along one axis: the interpolate
// kernel applied to the identity (it is linear and separable).
Tensor resample_matrix(int64_t in, int64_t out, InterpMode mode, bool align_corners) {
  // [1, in, in, 1] identity rows -> [1, in, out, 1]: column j of the result is A[:, j].
  Tensor eye = Tensor::zeros({1, in, in, 1});
  float* p = eye.data<float>();
  for (int64_t i = 0; i < in; ++i) p[i * in + i] = 1.0f;
  Tensor r = interpolate(eye, {out, 1}, mode, align_corners).contiguous_copy();
  // r[0, j, o, 0] = A[o, j]; return A^T (in, out) for X @ A^T.
  return r.view_as_shape({in, out});
}

namespace fz = nn::frozen;

// One frozen node as ONNX nodes: writes the output name and shape.
struct Emit {
  OnnxGraph& o;
  const fz::Node& n;
  const std::vector<std::string>& in;  // input names, in node order
  const std::vector<Shape>& sh;        // input shapes
  std::array<int64_t, 2> grid;         // R1 grid
  int& wcount;                         // initializer numbering (convs and resamples)
  std::string y;
  Shape s;

  void operator()(const fz::Conv& c) {
    const std::string base = n.name + "_" + std::to_string(wcount++);
    std::vector<std::string> ins{in[0], o.init_tensor(base + ".weight", c.weight)};
    if (c.bias.defined()) ins.push_back(o.init_tensor(base + ".bias", c.bias));
    const int64_t k = c.weight.size(2);
    y = o.node("Conv", ins,
               {aints("kernel_shape", {k, k}), aints("strides", {c.stride, c.stride}),
                aints("pads", {c.pad, c.pad, c.pad, c.pad})});
    s = {1, c.weight.size(0), (s[2] + 2 * c.pad - k) / c.stride + 1, (s[3] + 2 * c.pad - k) / c.stride + 1};
    if (c.act == fz::Act::silu) y = o.node("Mul", {y, o.node("Sigmoid", {y})});
    if (c.act == fz::Act::relu) y = o.node("Relu", {y});
  }
  void operator()(const fz::MaxPool& m) {
    y = o.node("MaxPool", {in[0]},
               {aints("kernel_shape", {m.k, m.k}), aints("strides", {1, 1}), aints("pads", {m.k / 2, m.k / 2, m.k / 2, m.k / 2})});
  }
  void operator()(const fz::Upsample& u) {
    const std::string scales = o.const_f32({4}, {1, 1, static_cast<float>(u.scale), static_cast<float>(u.scale)});
    // torch's nearest x2: src = floor(dst / 2).
    y = o.node("Resize", {in[0], o.const_f32({0}, {}), scales},
               {astr("mode", "nearest"), astr("coordinate_transformation_mode", "asymmetric"), astr("nearest_mode", "floor")});
    s[2] *= u.scale;
    s[3] *= u.scale;
  }
  void operator()(const fz::Concat&) {
    int64_t c = 0;
    for (const Shape& x : sh) c += x[1];
    y = o.node("Concat", in, {ai("axis", 1)});
    s[1] = c;
  }
  void operator()(const fz::Slice& sl) {
    y = o.node("Slice", {in[0], o.init_i64({sl.c0}), o.init_i64({sl.c0 + sl.len}), o.init_i64({1})});
    s[1] = sl.len;
  }
  void operator()(const fz::Add&) { y = o.node("Add", {in[0], in[1]}); }
  void operator()(const fz::Resample& r) {
    if (s[2] == grid[0] && s[3] == grid[1]) {
      y = in[0];
      return;
    }
    const nn::Resampling rs = nn::resampling_for(r.rule, r.level, s[2], grid[0]);
    // X [1,C,h,w] @ Aw^T (w, W') -> transpose -> @ Ah^T (h, H') -> transpose back.
    const Tensor aw = resample_matrix(s[3], grid[1], rs.mode, rs.align_corners);
    const Tensor ah = resample_matrix(s[2], grid[0], rs.mode, rs.align_corners);
    const std::string base = n.name + "_" + std::to_string(wcount++);
    std::string t = o.node("MatMul", {in[0], o.init_tensor(base + ".aw", aw)});
    t = o.node("Transpose", {t}, {aints("perm", {0, 1, 3, 2})});
    t = o.node("MatMul", {t, o.init_tensor(base + ".ah", ah)});
    y = o.node("Transpose", {t}, {aints("perm", {0, 1, 3, 2})});
    s[2] = grid[0];
    s[3] = grid[1];
  }
};

}  // namespace

void write_onnx(const std::string& path, const FrozenGraph& g, int64_t H, int64_t W,
                const std::map<std::string, std::string>& metadata) {
  if (H % 32 || W % 32) throw std::invalid_argument("write_onnx: H and W must be multiples of 32");
  NoGradGuard ng;
  OnnxGraph o;
  std::vector<std::string> val(static_cast<size_t>(g.num_values));
  val[static_cast<size_t>(g.input)] = "images";
  o.io(11, "images", {1, 3, H, W});
  std::vector<Shape> shape(static_cast<size_t>(g.num_values));
  shape[static_cast<size_t>(g.input)] = {1, 3, H, W};
  const std::array<int64_t, 2> grid{H / g.oracle_patch, W / g.oracle_patch};
  int wcount = 0;
  for (const Node& n : g.nodes) {
    std::vector<std::string> in;
    std::vector<Shape> sh;
    for (int v : n.in) {
      in.push_back(val[static_cast<size_t>(v)]);
      sh.push_back(shape[static_cast<size_t>(v)]);
    }
    Emit e{o, n, in, sh, grid, wcount, "", sh[0]};
    std::visit(e, n.op);
    val[static_cast<size_t>(n.out)] = e.y;
    shape[static_cast<size_t>(n.out)] = e.s;
  }

  // Detect decode (ultralytics Detect._inference with export=True layout).
  const int64_t nc = g.nc, R = g.reg_max, no = 4 * R + nc;
  std::vector<std::string> flat;
  std::vector<std::array<int64_t, 2>> hw;
  for (int v : g.maps) {
    const Shape& s = shape[static_cast<size_t>(v)];
    hw.push_back({s[2], s[3]});
    flat.push_back(o.node("Reshape", {val[static_cast<size_t>(v)], o.init_i64({1, no, -1})}));
  }
  const nn::Anchors an = nn::make_anchors(hw, g.strides);
  const int64_t A = an.size();
  const std::string cat = o.node("Concat", flat, {ai("axis", 2)});
  const std::string box = o.node("Slice", {cat, o.init_i64({0}), o.init_i64({4 * R}), o.init_i64({1})});
  const std::string cls = o.node("Slice", {cat, o.init_i64({4 * R}), o.init_i64({no}), o.init_i64({1})});
  std::string d = o.node("Reshape", {box, o.init_i64({1, 4, R, A})});
  d = o.node("Transpose", {d}, {aints("perm", {0, 2, 1, 3})});  // [1, R, 4, A]
  d = o.node("Softmax", {d}, {ai("axis", 1)});
  std::vector<float> bins(static_cast<size_t>(R));
  for (int64_t i = 0; i < R; ++i) bins[static_cast<size_t>(i)] = static_cast<float>(i);
  d = o.node("Conv", {d, o.const_f32({1, R, 1, 1}, bins)}, {aints("kernel_shape", {1, 1})});  // [1, 1, 4, A]
  d = o.node("Reshape", {d, o.init_i64({1, 4, A})});
  const std::string lt = o.node("Slice", {d, o.init_i64({0}), o.init_i64({2}), o.init_i64({1})});
  const std::string rb = o.node("Slice", {d, o.init_i64({2}), o.init_i64({4}), o.init_i64({1})});
  std::vector<float> anchors(static_cast<size_t>(2 * A)), strides(static_cast<size_t>(4 * A));
  for (int64_t a = 0; a < A; ++a) {
    anchors[static_cast<size_t>(a)] = an.x[static_cast<size_t>(a)];
    anchors[static_cast<size_t>(A + a)] = an.y[static_cast<size_t>(a)];
    for (int r = 0; r < 4; ++r) strides[static_cast<size_t>(r * A + a)] = an.stride[static_cast<size_t>(a)];
  }
  const std::string anc = o.const_f32({1, 2, A}, anchors);
  const std::string x1y1 = o.node("Sub", {anc, lt}), x2y2 = o.node("Add", {anc, rb});
  const std::string cxy = o.node("Mul", {o.node("Add", {x1y1, x2y2}), o.const_f32({1}, {0.5f})});
  const std::string wh = o.node("Sub", {x2y2, x1y1});
  const std::string dbox = o.node("Mul", {o.node("Concat", {cxy, wh}, {ai("axis", 1)}), o.const_f32({1, 4, A}, strides)});
  o.node("Concat", {dbox, o.node("Sigmoid", {cls})}, {ai("axis", 1)}, "output0");
  o.io(12, "output0", {1, 4 + nc, A});
  if (g.r1 >= 0) {
    const Shape& s = shape[static_cast<size_t>(g.r1)];
    o.node("Identity", {val[static_cast<size_t>(g.r1)]}, {}, "r1");
    o.io(12, "r1", s);
  }
  // The neck maps, for the features personalization pools on the boxes.
  for (size_t i = 0; i < g.feats.size(); ++i) {
    const std::string name = kOnnxFeatureOutputs[i];
    o.node("Identity", {val[static_cast<size_t>(g.feats[i])]}, {}, name);
    o.io(12, name, shape[static_cast<size_t>(g.feats[i])]);
  }
  const std::string bytes = o.serialise(metadata);
  util::write_file_atomic(path, bytes);
}

}  // namespace auxft::exporting
