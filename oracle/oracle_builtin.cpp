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
constexpr double kGainEps = 0.02;     // divisor floor of the gain normalisation (black cells stay finite)
constexpr double kMagFloor = 0.01;    // orientation histograms of flat cells fade to 0 (relative to mean I)
constexpr double kLbpThresh = 0.01;   // LBP bit: neighbour >= centre * (1 + kLbpRel) + kLbpThresh
constexpr double kLbpRel = 0.04;
constexpr int kHueBins = 8, kOriBins = 8, kLbpBins = 10;
constexpr int kFineRadius = 1, kCoarseRadius = 3;    // box radii of the two orientation scales
constexpr int kBandRadius[3] = {3, 6, 12};           // DoG-like band energies |B1 - B_r|
constexpr int kLbpRadius = 2;

// Descriptor layout (kLocal = 53) and the fixed standardisation (mu, sigma)
// of each group. Every colour/texture value is divided by the cell's mean
// intensity (gain invariance) except the log mean intensity itself.
enum : int {
  kChroma = 0,      // 2  mean chromaticity r, g
  kLogI = 2,        // 1  log mean intensity (weak weight)
  kChromaStd = 3,   // 2  std of r, g
  kRelStdRgb = 5,   // 3  std R, G, B / mean I
  kRelMeanOpp = 8,  // 2  mean O1, O2 / mean I
  kRelStdOpp = 10,  // 2  std O1, O2 / mean I
  kHue = 12,        // 8  hue histogram, weighted by chroma, sums to ~1
  kRelGrad = 20,    // 2  mean gradient magnitude / mean I, fine and coarse scale
  kOri = 22,        // 8  orientation histogram, fine scale
  kOri2 = 30,       // 8  orientation histogram, coarse scale
  kBand = 38,       // 3  band energies / mean I
  kBandRatio = 41,  // 2  band energies r=3, 6 over r=12 (contrast-free period cue)
  kLbp = 43,        // 10 LBP histogram on the smoothed image
  kEnd = 53
};
static_assert(kEnd == BuiltinOracle::kLocal);
static_assert(kOri == BuiltinOracle::kOriFirst && kOri2 == BuiltinOracle::kOri2First);

struct Standardise {
  std::array<double, kEnd> mu, sigma;
  Standardise() {
    auto set = [&](int from, int n, double m, double s) {
      for (int i = from; i < from + n; ++i) mu[i] = m, sigma[i] = s;
    };
    set(kChroma, 2, 1.0 / 3.0, 0.06);
    set(kLogI, 1, -1.0, 2.0);
    set(kChromaStd, 2, 0.02, 0.03);
    set(kRelStdRgb, 3, 0.15, 0.15);
    set(kRelMeanOpp, 2, 0.0, 0.25);
    set(kRelStdOpp, 2, 0.08, 0.1);
    set(kHue, kHueBins, 0.125, 0.2);
    set(kRelGrad, 2, 0.06, 0.08);
    set(kOri, kOriBins, 0.06, 0.06);
    set(kOri2, kOriBins, 0.06, 0.06);
    set(kBand, 3, 0.1, 0.1);
    set(kBandRatio, 2, 0.5, 0.3);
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

// Adds the gradient (gx, gy) to an unsigned orientation histogram weighted by
// its magnitude; returns the magnitude.
inline double add_orientation(double* hist, double gx, double gy) {
  const double m = std::sqrt(gx * gx + gy * gy);
  if (m > 0.0) {
    double phi = std::atan2(gy, gx);  // unsigned orientation in [0, pi)
    if (phi < 0.0) phi += kPi;
    if (phi >= kPi) phi -= kPi;
    soft_bin(hist, kOriBins, phi / kPi * kOriBins, m);
  }
  return m;
}

// One image: its RGB planes and box means of the intensity I = (R+G+B)/3.
// box[k] (H x W) is the mean of I over the (2r+1)^2 window clipped to the
// image (symmetric under mirroring), r = kFineRadius, kCoarseRadius, then
// kBandRadius. Reads outside the image clamp to the edge.
struct Planes {
  const float* r;
  const float* g;
  const float* b;
  const double* box[5];
  int64_t H, W;
  double at(int k, int64_t y, int64_t x) const {
    return box[k][std::clamp<int64_t>(y, 0, H - 1) * W + std::clamp<int64_t>(x, 0, W - 1)];
  }
};
constexpr int kBoxRadius[5] = {kFineRadius, kCoarseRadius, kBandRadius[0], kBandRadius[1], kBandRadius[2]};

// Fills the five box-mean planes of one image from an integral image of I.
void box_planes(const float* r, const float* g, const float* b, int64_t H, int64_t W, double* out) {
  std::vector<double> sum(static_cast<size_t>((H + 1) * (W + 1)), 0.0);
  for (int64_t y = 0; y < H; ++y) {
    double row = 0.0;
    for (int64_t x = 0; x < W; ++x) {
      const int64_t i = y * W + x;
      row += (static_cast<double>(r[i]) + g[i] + b[i]) / 3.0;
      sum[(y + 1) * (W + 1) + x + 1] = sum[y * (W + 1) + x + 1] + row;
    }
  }
  parallel_for(H, W * 5 * 8, [&](int64_t lo, int64_t hi) {
    for (int k = 0; k < 5; ++k) {
      const int64_t rad = kBoxRadius[k];
      for (int64_t y = lo; y < hi; ++y) {
        const int64_t y0 = std::max<int64_t>(0, y - rad), y1 = std::min(H, y + rad + 1);
        for (int64_t x = 0; x < W; ++x) {
          const int64_t x0 = std::max<int64_t>(0, x - rad), x1 = std::min(W, x + rad + 1);
          const double s = sum[y1 * (W + 1) + x1] - sum[y0 * (W + 1) + x1] - sum[y1 * (W + 1) + x0] + sum[y0 * (W + 1) + x0];
          out[(k * H + y) * W + x] = s / static_cast<double>((y1 - y0) * (x1 - x0));
        }
      }
    }
  });
}

// The 53 local descriptors of the cell whose top-left pixel is (y0, x0).
void describe_cell(const Planes& im, int64_t y0, int64_t x0, int64_t p, double* f) {
  double s[kEnd] = {0};
  double sq[7] = {0};  // sums of squares: R, G, B, O1, O2, r, g
  double sum_i = 0.0, mag[2] = {0.0, 0.0}, chroma_sum = 0.0, band[3] = {0.0, 0.0, 0.0};
  constexpr int R2 = kLbpRadius, C3 = kCoarseRadius;
  static constexpr int dy[8] = {-R2, -R2, -R2, 0, R2, R2, R2, 0}, dx[8] = {-R2, 0, R2, R2, R2, 0, -R2, -R2};
  for (int64_t y = y0; y < y0 + p; ++y) {
    for (int64_t x = x0; x < x0 + p; ++x) {
      const double R = im.r[y * im.W + x], G = im.g[y * im.W + x], B = im.b[y * im.W + x];
      const double o1 = (R - G) * kInvSqrt2, o2 = (R + G - 2.0 * B) * kInvSqrt6, S = R + G + B;
      sum_i += S / 3.0;
      s[kRelStdRgb] += R, s[kRelStdRgb + 1] += G, s[kRelStdRgb + 2] += B;
      sq[0] += R * R, sq[1] += G * G, sq[2] += B * B;
      s[kRelMeanOpp] += o1, s[kRelMeanOpp + 1] += o2;
      sq[3] += o1 * o1, sq[4] += o2 * o2;
      const double cr = (R + kChromaEps) / (S + 3.0 * kChromaEps), cg = (G + kChromaEps) / (S + 3.0 * kChromaEps);
      s[kChroma] += cr, s[kChroma + 1] += cg;
      sq[5] += cr * cr, sq[6] += cg * cg;
      const double chroma = std::sqrt(o1 * o1 + o2 * o2);
      chroma_sum += chroma;
      if (chroma > 0.0) soft_bin(s + kHue, kHueBins, (std::atan2(o2, o1) + kPi) / (2.0 * kPi) * kHueBins, chroma);
      // Texture on the smoothed intensity, at two scales.
      mag[0] += add_orientation(s + kOri, 0.5 * (im.at(0, y, x + 1) - im.at(0, y, x - 1)),
                                0.5 * (im.at(0, y + 1, x) - im.at(0, y - 1, x)));
      mag[1] += add_orientation(s + kOri2, (im.at(1, y, x + C3) - im.at(1, y, x - C3)) / (2.0 * C3),
                                (im.at(1, y + C3, x) - im.at(1, y - C3, x)) / (2.0 * C3));
      const double fine = im.at(0, y, x);
      for (int k = 0; k < 3; ++k) band[k] += std::abs(fine - im.at(2 + k, y, x));
      int bits[8], ones = 0, transitions = 0;
      for (int k = 0; k < 8; ++k) {
        bits[k] = im.at(0, y + dy[k], x + dx[k]) >= fine * (1.0 + kLbpRel) + kLbpThresh ? 1 : 0;
        ones += bits[k];
      }
      for (int k = 0; k < 8; ++k) transitions += bits[k] != bits[(k + 1) % 8];
      s[kLbp + (transitions <= 2 ? ones : 9)] += 1.0;
    }
  }
  const double n = static_cast<double>(p * p), mean_i = sum_i / n, gain = mean_i + kGainEps;
  auto stdev = [&](double sum, double sumsq) { return std::sqrt(std::max(0.0, sumsq / n - (sum / n) * (sum / n))); };
  for (int i = 0; i < 2; ++i) {
    f[kChroma + i] = s[kChroma + i] / n;
    f[kChromaStd + i] = stdev(s[kChroma + i], sq[5 + i]);
    f[kRelMeanOpp + i] = s[kRelMeanOpp + i] / n / gain;
    f[kRelStdOpp + i] = stdev(s[kRelMeanOpp + i], sq[3 + i]) / gain;
    f[kRelGrad + i] = mag[i] / n / gain;
  }
  f[kLogI] = std::log(gain);
  for (int i = 0; i < 3; ++i) f[kRelStdRgb + i] = stdev(s[kRelStdRgb + i], sq[i]) / gain;
  for (int i = 0; i < kHueBins; ++i) f[kHue + i] = s[kHue + i] / (chroma_sum + n * kMagFloor * gain);
  for (int i = 0; i < kOriBins; ++i) {
    f[kOri + i] = s[kOri + i] / (mag[0] + n * kMagFloor * gain);
    f[kOri2 + i] = s[kOri2 + i] / (mag[1] + n * kMagFloor * gain);
  }
  for (int k = 0; k < 3; ++k) f[kBand + k] = band[k] / n / gain;
  for (int k = 0; k < 2; ++k) f[kBandRatio + k] = band[k] / (band[2] + n * kMagFloor * gain);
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
  def << "auxft builtin oracle v2 patch " << kPatch << " channels " << kChannels << " raw " << kRaw << " eps "
      << kChromaEps << " " << kGainEps << " " << kMagFloor << " " << kLbpThresh << " " << kLbpRel << " radii";
  for (int r : kBoxRadius) def << " " << r;
  def << " lbp " << kLbpRadius;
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
  info_.output = "builtin-v2";
}

void BuiltinOracle::describe(const Tensor& images_in, std::vector<float>& raw) const {
  const Tensor images = images_in.is_contiguous() ? images_in : images_in.contiguous_copy();
  const int64_t B = images.size(0), H = images.size(2), W = images.size(3);
  const int64_t gh = H / kPatch, gw = W / kPatch, N = gh * gw;
  raw.assign(static_cast<size_t>(B * kRaw * N), 0.0f);
  const float* px = images.data<float>();
  // Local descriptors, one item per row of cells.
  std::vector<double> local(static_cast<size_t>(B * N * kLocal));
  const int64_t plane = 5 * H * W;
  std::vector<double> boxes(static_cast<size_t>(B * plane));
  for (int64_t b = 0; b < B; ++b) {
    const float* base = px + b * 3 * H * W;
    box_planes(base, base + H * W, base + 2 * H * W, H, W, boxes.data() + b * plane);
  }
  parallel_for(B * gh, gw * kPatch * kPatch * 100, [&](int64_t lo, int64_t hi) {
    for (int64_t item = lo; item < hi; ++item) {
      const int64_t b = item / gh, r = item % gh;
      const float* base = px + b * 3 * H * W;
      const double* bx = boxes.data() + b * plane;
      const Planes im{base, base + H * W, base + 2 * H * W, {bx, bx + H * W, bx + 2 * H * W, bx + 3 * H * W, bx + 4 * H * W}, H, W};
      for (int64_t c = 0; c < gw; ++c)
        describe_cell(im, r * kPatch, c * kPatch, kPatch, &local[static_cast<size_t>(((b * N) + r * gw + c) * kLocal)]);
    }
  });
  // raw (B, 106, N): local, then the 3x3 neighbourhood mean.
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
  // out_b (384, N) = P (384, 106) raw_b (106, N)
  for (int64_t b = 0; b < B; ++b)
    gemm<float>(false, false, kChannels, N, kRaw, 1.0f, proj_.data(), kRaw, raw.data() + b * kRaw * N, N, 0.0f,
                out.data<float>() + b * kChannels * N, N);
  return out;
}

}  // namespace auxft::oracle
