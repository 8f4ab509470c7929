// BatchNorm folding (see fold_bn.h).
#include "export/fold_bn.h"

#include <cmath>
#include <stdexcept>

namespace auxft::exporting {
namespace {

const std::string kConvWeight = ".conv.weight";
const std::string kBatchNormTensors[] = {".bn.weight", ".bn.bias", ".bn.running_mean", ".bn.running_var"};

bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() > suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

// The Conv blocks of a state dict: name -> tensor, and the test for "P is a Conv block".
class ConvBlocks {
 public:
  explicit ConvBlocks(const nn::NamedTensors& state) : by_name_(state.begin(), state.end()) {}
  // The block prefix P when `name` is P.conv.weight of a block with a BatchNorm, else "".
  std::string block_of_weight(const std::string& name) const {
    if (!ends_with(name, kConvWeight)) return "";
    const std::string p = name.substr(0, name.size() - kConvWeight.size());
    return by_name_.count(p + ".bn.weight") ? p : "";
  }
  // True for P.bn.* of a block (folded into P.conv.weight, so dropped).
  bool folded_away(const std::string& name) const {
    const size_t bn = name.find(".bn.");
    return bn != std::string::npos && by_name_.count(name.substr(0, bn) + kConvWeight);
  }
  const Tensor& get(const std::string& k) const {
    auto it = by_name_.find(k);
    if (it == by_name_.end()) throw std::runtime_error("fold_batchnorm: missing " + k);
    return it->second;
  }
  // Throws unless P.conv.weight is [oc >= 1, ...] and every P.bn.* is [oc]; returns oc.
  int64_t checked_out_channels(const std::string& p) const {
    const Tensor& w = get(p + kConvWeight);
    if (w.dim() < 2 || w.size(0) < 1 || w.numel() == 0)
      throw std::runtime_error("fold_batchnorm: " + p + kConvWeight + " has shape " + shape_str(w.shape()) +
                               ", expected [out_channels >= 1, in_channels, ...] with no zero size");
    const int64_t oc = w.size(0);
    for (const std::string& suffix : kBatchNormTensors) {
      const Tensor& t = get(p + suffix);
      if (t.shape() != Shape{oc})
        throw std::runtime_error("fold_batchnorm: " + p + suffix + " has shape " + shape_str(t.shape()) + ", expected [" +
                                 std::to_string(oc) + "] (the output channels of " + p + kConvWeight + ")");
    }
    return oc;
  }

 private:
  std::map<std::string, Tensor> by_name_;
};

}  // namespace

nn::NamedTensors fold_batchnorm(const nn::NamedTensors& state, double eps) {
  const ConvBlocks blocks(state);
  nn::NamedTensors out;
  for (const auto& [name, t] : state) {
    if (blocks.folded_away(name)) continue;  // folded below
    const std::string prefix = blocks.block_of_weight(name);
    if (prefix.empty()) {
      out.emplace_back(name, t);
      continue;
    }
    const int64_t oc = blocks.checked_out_channels(prefix);
    const Tensor w = t.to(DType::f64).contiguous_copy();
    const auto bn = [&](const char* s) { return blocks.get(prefix + s).to(DType::f64).contiguous_copy(); };
    const Tensor g = bn(".bn.weight"), b = bn(".bn.bias"), m = bn(".bn.running_mean"), v = bn(".bn.running_var");
    const int64_t per = w.numel() / oc;  // oc >= 1 (checked)
    Tensor wf = Tensor::empty(w.shape(), DType::f32), bf = Tensor::empty({oc}, DType::f32);
    const double* pw = w.data<double>();
    const double *pg = g.data<double>(), *pb = b.data<double>(), *pm = m.data<double>(), *pv = v.data<double>();
    float* ow = wf.data<float>();
    float* ob = bf.data<float>();
    for (int64_t o = 0; o < oc; ++o) {
      const double s = pg[o] / std::sqrt(pv[o] + eps);
      for (int64_t i = 0; i < per; ++i) ow[o * per + i] = static_cast<float>(pw[o * per + i] * s);
      ob[o] = static_cast<float>(pb[o] - pm[o] * s);
    }
    out.emplace_back(name, wf);
    out.emplace_back(prefix + ".conv.bias", bf);
  }
  return out;
}

std::map<std::string, Shape> folded_shapes(const nn::NamedTensors& state) {
  const ConvBlocks blocks(state);
  std::map<std::string, Shape> out;
  for (const auto& [name, t] : state) {
    if (blocks.folded_away(name)) continue;
    out[name] = t.shape();
    const std::string prefix = blocks.block_of_weight(name);
    if (!prefix.empty()) out[prefix + ".conv.bias"] = {blocks.checked_out_channels(prefix)};
  }
  return out;
}

}  // namespace auxft::exporting
