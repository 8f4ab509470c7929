// The built-in oracle (see oracle/oracle_builtin.h and docs/oracle.md).
#include "oracle/oracle_builtin.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <sstream>

#include "core/kernels/gemm.h"
#include "core/kernels/parallel.h"
#include "core/random.h"
#include "util/sha256.h"

namespace auxft::oracle {

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kInvSqrt2 = 0.70710678118654752440, kInvSqrt6 = 0.40824829046386301637;
constexpr double kChromaEps = 0.01;   // chromaticity of black is neutral (1/3), not 0/0
constexpr double kMagFloor = 0.01;    // orientation histograms of flat cells fade to 0
constexpr double kLbpThresh = 0.02;   // ~5/255: sensor noise does not flip LBP bits in flat areas
constexpr int kHueBins = 8, kOriBins = 8, kLbpBins = 10;

// Descriptor layout (kLocal = 39) and the fixed standardisation (mu, sigma)
// of each group, chosen so that every group spans roughly unit range on
// natural and synthetic photos.
enum : int {
  kMeanRgb = 0,     // 3
  kStdRgb = 3,      // 3
  kMeanOpp = 6,     // 2
  kStdOpp = 8,      // 2
  kChroma = 10,     // 2
  kHue = 12,        // 8
  kGradMag = 20,    // 1
  kOri = 21,        // 8
  kLbp = 29,        // 10
  kEnd = 39
};
static_assert(kEnd == BuiltinOracle::kLocal);

struct Standardise {
  std::array<double, kEnd> mu, sigma;
  Standardise() {
    auto set = [&](int from, int n, double m, double s) {
      for (int i = from; i < from + n; ++i) mu[i] = m, sigma[i] = s;
    };
    set(kMeanRgb, 3, 0.45, 0.25);
    set(kStdRgb, 3, 0.08, 0.08);
    set(kMeanOpp, 2, 0.0, 0.1);
    set(kStdOpp, 2, 0.04, 0.04);
    set(kChroma, 2, 1.0 / 3.0, 0.08);
    set(kHue, kHueBins, 0.02, 0.04);
    set(kGradMag, 1, 0.03, 0.04);
    set(kOri, kOriBins, 0.06, 0.08);
    set(kLbp, kLbpBins, 0.1, 0.15);
  }
};
const Standardise& standardise() {
  static const Standardise s;
  return s;
}

// Soft circular binning of u in [0, bins): bin centres at k + 0.5.
inline void soft_bin(double* hist, int bins, double u, double w) {
  const double t = u - 0.5;
  const double k0 = std::floor(t);
  const double f = t - k0;
  const int a = ((static_cast<int>(k0) % bins) + bins) % bins, b = (a + 1) % bins;
  hist[a] += w * (1.0 - f);
  hist[b] += w * f;
}

// One image: its RGB planes, and the intensity I = (R+G+B)/3 precomputed on
// a 1-pixel edge-replicated border, so the gradient and LBP neighbours are
// plain loads.
struct Planes {
  const float* r;
  const float* g;
  const float* b;
  const double* I;  // (H+2) x (W+2), I[(y+1)*(W+2) + (x+1)] for y in [-1, H], x in [-1, W]
  int64_t H, W;
  double intensity(int64_t y, int64_t x) const { return I[(y + 1) * (W + 2) + (x + 1)]; }
};

// Fills the padded intensity plane of one image (row-parallel).
void intensity_plane(const float* r, const float* g, const float* b, int64_t H, int64_t W, double* I) {
  parallel_for(H + 2, (W + 2) * 4, [&](int64_t lo, int64_t hi) {
    for (int64_t yy = lo; yy < hi; ++yy) {
      const int64_t y = std::clamp<int64_t>(yy - 1, 0, H - 1);
      for (int64_t xx = 0; xx < W + 2; ++xx) {
        const int64_t x = std::clamp<int64_t>(xx - 1, 0, W - 1), i = y * W + x;
        I[yy * (W + 2) + xx] = (static_cast<double>(r[i]) + g[i] + b[i]) / 3.0;
      }
    }
  });
}

// The 39 local descriptors of the cell whose top-left pixel is (y0, x0).
void describe_cell(const Planes& im, int64_t y0, int64_t x0, int64_t p, double* f) {
  double s[kEnd] = {0};
  double sq[6] = {0};  // sum of squares: R, G, B, O1, O2
  double mag_sum = 0.0;
  static constexpr int dy[8] = {-1, -1, -1, 0, 1, 1, 1, 0}, dx[8] = {-1, 0, 1, 1, 1, 0, -1, -1};
  for (int64_t y = y0; y < y0 + p; ++y) {
    for (int64_t x = x0; x < x0 + p; ++x) {
      const double R = im.r[y * im.W + x], G = im.g[y * im.W + x], B = im.b[y * im.W + x];
      const double o1 = (R - G) * kInvSqrt2, o2 = (R + G - 2.0 * B) * kInvSqrt6, S = R + G + B;
      s[kMeanRgb] += R, s[kMeanRgb + 1] += G, s[kMeanRgb + 2] += B;
      sq[0] += R * R, sq[1] += G * G, sq[2] += B * B;
      s[kMeanOpp] += o1, s[kMeanOpp + 1] += o2;
      sq[3] += o1 * o1, sq[4] += o2 * o2;
      s[kChroma] += (R + kChromaEps) / (S + 3.0 * kChromaEps);
      s[kChroma + 1] += (G + kChromaEps) / (S + 3.0 * kChromaEps);
      const double chroma = std::sqrt(o1 * o1 + o2 * o2);
      if (chroma > 0.0) soft_bin(s + kHue, kHueBins, (std::atan2(o2, o1) + kPi) / (2.0 * kPi) * kHueBins, chroma);
      // Texture on the intensity.
      const double gx = 0.5 * (im.intensity(y, x + 1) - im.intensity(y, x - 1));
      const double gy = 0.5 * (im.intensity(y + 1, x) - im.intensity(y - 1, x));
      const double m = std::sqrt(gx * gx + gy * gy);
      mag_sum += m;
      if (m > 0.0) {
        double phi = std::atan2(gy, gx);  // unsigned orientation in [0, pi)
        if (phi < 0.0) phi += kPi;
        if (phi >= kPi) phi -= kPi;
        soft_bin(s + kOri, kOriBins, phi / kPi * kOriBins, m);
      }
      const double c = S / 3.0;
      int bits[8], ones = 0, transitions = 0;
      for (int k = 0; k < 8; ++k) {
        bits[k] = im.intensity(y + dy[k], x + dx[k]) >= c + kLbpThresh ? 1 : 0;
        ones += bits[k];
      }
      for (int k = 0; k < 8; ++k) transitions += bits[k] != bits[(k + 1) % 8];
      s[kLbp + (transitions <= 2 ? ones : 9)] += 1.0;
    }
  }
  const double n = static_cast<double>(p * p);
  for (int i = 0; i < 3; ++i) {
    f[kMeanRgb + i] = s[kMeanRgb + i] / n;
    f[kStdRgb + i] = std::sqrt(std::max(0.0, sq[i] / n - f[kMeanRgb + i] * f[kMeanRgb + i]));
  }
  for (int i = 0; i < 2; ++i) {
    f[kMeanOpp + i] = s[kMeanOpp + i] / n;
    f[kStdOpp + i] = std::sqrt(std::max(0.0, sq[3 + i] / n - f[kMeanOpp + i] * f[kMeanOpp + i]));
    f[kChroma + i] = s[kChroma + i] / n;
  }
  for (int i = 0; i < kHueBins; ++i) f[kHue + i] = s[kHue + i] / n;
  f[kGradMag] = mag_sum / n;
  for (int i = 0; i < kOriBins; ++i) f[kOri + i] = s[kOri + i] / (mag_sum + n * kMagFloor);
  for (int i = 0; i < kLbpBins; ++i) f[kLbp + i] = s[kLbp + i] / n;
  const Standardise& st = standardise();
  for (int i = 0; i < kEnd; ++i) f[i] = (f[i] - st.mu[i]) / st.sigma[i];
}

}  // namespace

BuiltinOracle::BuiltinOracle() {
  Generator gen(kSeed);
  proj_.resize(static_cast<size_t>(kChannels * kRaw));
  const double scale = 1.0 / std::sqrt(static_cast<double>(kRaw));
  for (auto& v : proj_) v = static_cast<float>(gen.normal() * scale);
  // The hash covers everything that defines the features: a change to the
  // constants or the projection gives caches a different fingerprint.
  std::ostringstream def;
  def.precision(17);
  def << "auxft builtin oracle v1 patch " << kPatch << " channels " << kChannels << " raw " << kRaw << " eps "
      << kChromaEps << " " << kMagFloor << " " << kLbpThresh;
  for (int i = 0; i < kEnd; ++i) def << " " << standardise().mu[i] << "/" << standardise().sigma[i];
  util::Sha256 h;
  const std::string d = def.str();
  h.update(d.data(), d.size());
  h.update(proj_.data(), proj_.size() * sizeof(float));
  info_.name = "builtin";
  info_.weights_hash = "sha256:" + h.hex_digest();
  info_.channels = kChannels;
  info_.patch = kPatch;
  info_.normalisation = "unit";
  info_.output = "builtin-v1";
}

void BuiltinOracle::describe(const Tensor& images_in, std::vector<float>& raw) const {
  const Tensor images = images_in.is_contiguous() ? images_in : images_in.contiguous_copy();
  const int64_t B = images.size(0), H = images.size(2), W = images.size(3);
  const int64_t gh = H / kPatch, gw = W / kPatch, N = gh * gw;
  raw.assign(static_cast<size_t>(B * kRaw * N), 0.0f);
  const float* px = images.data<float>();
  // Local descriptors, one item per row of cells.
  std::vector<double> local(static_cast<size_t>(B * N * kLocal));
  const int64_t plane = (H + 2) * (W + 2);
  std::vector<double> intensity(static_cast<size_t>(B * plane));
  for (int64_t b = 0; b < B; ++b) {
    const float* base = px + b * 3 * H * W;
    intensity_plane(base, base + H * W, base + 2 * H * W, H, W, intensity.data() + b * plane);
  }
  parallel_for(B * gh, gw * kPatch * kPatch * 100, [&](int64_t lo, int64_t hi) {
    for (int64_t item = lo; item < hi; ++item) {
      const int64_t b = item / gh, r = item % gh;
      const float* base = px + b * 3 * H * W;
      const Planes im{base, base + H * W, base + 2 * H * W, intensity.data() + b * plane, H, W};
      for (int64_t c = 0; c < gw; ++c)
        describe_cell(im, r * kPatch, c * kPatch, kPatch, &local[static_cast<size_t>(((b * N) + r * gw + c) * kLocal)]);
    }
  });
  // raw (B, 78, N): local, then the 3x3 neighbourhood mean.
  parallel_for(B * gh, gw * kRaw * 9, [&](int64_t lo, int64_t hi) {
    for (int64_t item = lo; item < hi; ++item) {
      const int64_t b = item / gh, r = item % gh;
      float* out = raw.data() + b * kRaw * N;
      for (int64_t c = 0; c < gw; ++c) {
        const int64_t n = r * gw + c;
        double ctx[kLocal] = {0};
        int count = 0;
        for (int64_t rr = std::max<int64_t>(0, r - 1); rr <= std::min(gh - 1, r + 1); ++rr)
          for (int64_t cc = std::max<int64_t>(0, c - 1); cc <= std::min(gw - 1, c + 1); ++cc, ++count) {
            const double* f = &local[static_cast<size_t>((b * N + rr * gw + cc) * kLocal)];
            for (int64_t k = 0; k < kLocal; ++k) ctx[k] += f[k];
          }
        const double* f = &local[static_cast<size_t>((b * N + n) * kLocal)];
        for (int64_t k = 0; k < kLocal; ++k) {
          out[k * N + n] = static_cast<float>(f[k]);
          out[(kLocal + k) * N + n] = static_cast<float>(ctx[k] / count);
        }
      }
    }
  });
}

Tensor BuiltinOracle::descriptors(const Tensor& images) const {
  check_oracle_input(info_, images);
  std::vector<float> raw;
  describe(images, raw);
  const int64_t B = images.size(0), gh = images.size(2) / kPatch, gw = images.size(3) / kPatch;
  Tensor out = Tensor::empty({B, kRaw, gh, gw});
  std::memcpy(out.data<float>(), raw.data(), raw.size() * sizeof(float));
  return out;
}

Tensor BuiltinOracle::compute(const Tensor& images) {
  check_oracle_input(info_, images);
  std::vector<float> raw;
  describe(images, raw);
  const int64_t B = images.size(0), gh = images.size(2) / kPatch, gw = images.size(3) / kPatch, N = gh * gw;
  Tensor out = Tensor::empty({B, kChannels, gh, gw});
  // out_b (384, N) = P (384, 78) raw_b (78, N)
  for (int64_t b = 0; b < B; ++b)
    gemm<float>(false, false, kChannels, N, kRaw, 1.0f, proj_.data(), kRaw, raw.data() + b * kRaw * N, N, 0.0f,
                out.data<float>() + b * kChannels * N, N);
  return out;
}

}  // namespace auxft::oracle
