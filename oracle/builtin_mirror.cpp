// The exact mirror of built-in oracle targets (see oracle/builtin_mirror.h).
#include "oracle/builtin_mirror.h"

#include <cmath>
#include <stdexcept>
#include <string>

#include "data/transforms.h"
#include "oracle/oracle_builtin.h"

namespace auxft::oracle {
namespace {

// The orientation histograms (fine and coarse scale) in the built-in oracle's
// local descriptors; the context copies follow at + kLocal.
constexpr int kOrientationFirst[2] = {BuiltinOracle::kOriFirst, BuiltinOracle::kOri2First};
constexpr int kOrientationBins = BuiltinOracle::kOriBins;

// X (n x m) = G^-1 B for a symmetric positive definite G (n x n), by Cholesky.
std::vector<double> solve_spd(std::vector<double> G, std::vector<double> B, int n, int m) {
  for (int j = 0; j < n; ++j) {  // G = L L^T, L stored in the lower triangle
    double d = G[j * n + j];
    for (int k = 0; k < j; ++k) d -= G[j * n + k] * G[j * n + k];
    if (!(d > 0)) throw std::runtime_error("builtin mirror: the projection is not of full column rank");
    G[j * n + j] = std::sqrt(d);
    for (int i = j + 1; i < n; ++i) {
      double s = G[i * n + j];
      for (int k = 0; k < j; ++k) s -= G[i * n + k] * G[j * n + k];
      G[i * n + j] = s / G[j * n + j];
    }
  }
  for (int c = 0; c < m; ++c) {
    for (int i = 0; i < n; ++i) {  // L y = b
      double s = B[i * m + c];
      for (int k = 0; k < i; ++k) s -= G[i * n + k] * B[k * m + c];
      B[i * m + c] = s / G[i * n + i];
    }
    for (int i = n - 1; i >= 0; --i) {  // L^T x = y
      double s = B[i * m + c];
      for (int k = i + 1; k < n; ++k) s -= G[k * n + i] * B[k * m + c];
      B[i * m + c] = s / G[i * n + i];
    }
  }
  return B;
}

}  // namespace

std::vector<int> builtin_mirror_permutation() {
  std::vector<int> perm(BuiltinOracle::kRaw);
  for (int i = 0; i < BuiltinOracle::kRaw; ++i) perm[i] = i;
  for (int copy = 0; copy < 2; ++copy)  // local, then context
    for (int hist : kOrientationFirst) {
      const int first = copy * static_cast<int>(BuiltinOracle::kLocal) + hist;
      for (int k = 0; k < kOrientationBins; ++k) perm[first + k] = first + kOrientationBins - 1 - k;
    }
  return perm;
}

BuiltinMirror::BuiltinMirror(const std::vector<float>& projection, const std::vector<int>& perm) {
  const int R = static_cast<int>(perm.size());
  if (R == 0 || projection.size() % perm.size() != 0)
    throw std::invalid_argument("builtin mirror: projection of " + std::to_string(projection.size()) +
                                " values does not fit a permutation of " + std::to_string(R));
  channels_ = static_cast<int64_t>(projection.size() / perm.size());
  const int C = static_cast<int>(channels_);
  // P^+ = (P^T P)^-1 P^T, (R x C).
  std::vector<double> G(static_cast<size_t>(R) * R, 0.0), Pt(static_cast<size_t>(R) * C);
  for (int i = 0; i < R; ++i)
    for (int c = 0; c < C; ++c) Pt[i * C + c] = projection[static_cast<size_t>(c) * R + i];
  for (int i = 0; i < R; ++i)
    for (int j = 0; j < R; ++j) {
      double s = 0;
      for (int c = 0; c < C; ++c) s += Pt[i * C + c] * Pt[j * C + c];
      G[i * R + j] = s;
    }
  const std::vector<double> pinv = solve_spd(std::move(G), Pt, R, C);
  for (int i = 0; i < R; ++i)
    if (perm[i] != i) moved_.push_back(i);
  const size_t S = moved_.size();
  ps_.resize(static_cast<size_t>(C) * S);
  d_.resize(S * C);
  for (size_t j = 0; j < S; ++j) {
    const int i = moved_[j];
    for (int c = 0; c < C; ++c) {
      ps_[c * S + j] = projection[static_cast<size_t>(c) * R + i];
      d_[j * C + c] = pinv[static_cast<size_t>(perm[i]) * C + c] - pinv[static_cast<size_t>(i) * C + c];
    }
  }
}

Tensor BuiltinMirror::mirror(const Tensor& target) const {
  if (!target.defined() || (target.dim() != 3 && target.dim() != 4) || target.size(-3) != channels_)
    throw std::invalid_argument("builtin mirror: expected a [" + std::to_string(channels_) + ", h, w] or [B, " +
                                std::to_string(channels_) + ", h, w] target; got " +
                                (target.defined() ? shape_str(target.shape()) : std::string("undefined")));
  Tensor out = data::hflip_target(target.dtype() == DType::f32 ? target : target.to(DType::f32));
  const int64_t C = channels_, N = target.size(-1) * target.size(-2), B = out.numel() / (C * N);
  const size_t S = moved_.size();
  std::vector<double> d(S * static_cast<size_t>(N)), acc(static_cast<size_t>(N));
  for (int64_t b = 0; b < B; ++b) {
    float* x = out.data<float>() + b * C * N;  // hflip(T) of this image, corrected in place
    // d = (P^+_{perm(S)} - P^+_S) x: the change of the moved descriptors per cell.
    std::fill(d.begin(), d.end(), 0.0);
    for (size_t j = 0; j < S; ++j)
      for (int64_t c = 0; c < C; ++c) {
        const double w = d_[j * C + c];
        double* dj = d.data() + j * N;
        const float* xc = x + c * N;
        for (int64_t n = 0; n < N; ++n) dj[n] += w * xc[n];
      }
    for (int64_t c = 0; c < C; ++c) {  // x += P_S d, channel by channel
      float* xc = x + c * N;
      for (int64_t n = 0; n < N; ++n) acc[n] = xc[n];
      for (size_t j = 0; j < S; ++j) {
        const double w = ps_[c * S + j];
        const double* dj = d.data() + j * N;
        for (int64_t n = 0; n < N; ++n) acc[n] += w * dj[n];
      }
      for (int64_t n = 0; n < N; ++n) xc[n] = static_cast<float>(acc[n]);
    }
  }
  return out;
}

bool has_exact_mirror(const OracleInfo& info) {
  static const std::string hash = BuiltinOracle().info().weights_hash;
  return info.name == "builtin" && info.weights_hash == hash;
}

const BuiltinMirror& builtin_mirror() {
  static const BuiltinMirror m(BuiltinOracle().projection());
  return m;
}

}  // namespace auxft::oracle
