// BatchNorm folding (see fold_bn.h).
#include "export/fold_bn.h"

#include <cmath>
#include <map>
#include <stdexcept>

namespace auxft::exporting {

nn::NamedTensors fold_batchnorm(const nn::NamedTensors& state, double eps) {
  std::map<std::string, Tensor> by_name(state.begin(), state.end());
  auto get = [&](const std::string& k) -> const Tensor& {
    auto it = by_name.find(k);
    if (it == by_name.end()) throw std::runtime_error("fold_batchnorm: missing " + k);
    return it->second;
  };
  nn::NamedTensors out;
  const std::string wsuf = ".conv.weight", bnsuf = ".bn.";
  for (const auto& [name, t] : state) {
    const size_t bn = name.find(bnsuf);
    if (bn != std::string::npos && by_name.count(name.substr(0, bn) + wsuf)) continue;  // folded below
    const bool conv_w = name.size() > wsuf.size() && name.compare(name.size() - wsuf.size(), wsuf.size(), wsuf) == 0;
    const std::string prefix = conv_w ? name.substr(0, name.size() - wsuf.size()) : "";
    if (!conv_w || !by_name.count(prefix + ".bn.weight")) {
      out.emplace_back(name, t);
      continue;
    }
    const Tensor w = t.to(DType::f64).contiguous_copy();
    const Tensor g = get(prefix + ".bn.weight").to(DType::f64), b = get(prefix + ".bn.bias").to(DType::f64);
    const Tensor m = get(prefix + ".bn.running_mean").to(DType::f64), v = get(prefix + ".bn.running_var").to(DType::f64);
    const int64_t oc = w.size(0), per = w.numel() / oc;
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

}  // namespace auxft::exporting
