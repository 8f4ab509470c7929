// The built-in oracle ("builtin"): a fixed, weight-free descriptor of colour
// and texture on DINOv2's grid (one 384-d vector per 14x14 patch), so that
// cache-oracle, Translator training and personalization run on a fresh
// machine without a checkpoint. Full definition and rationale: docs/oracle.md.
//
// Per 14x14 cell of the RGB image x in [0,1] (39 local descriptors):
//   colour   mean and std of R, G, B; mean and std of the opponent channels
//            O1 = (R-G)/sqrt2, O2 = (R+G-2B)/sqrt6; mean chromaticity
//            r = (R+e)/(S+3e), g = (G+e)/(S+3e), S = R+G+B, e = 0.01;
//            an 8-bin hue histogram (angle of (O1,O2)) weighted by the
//            chroma sqrt(O1^2+O2^2), soft-binned, divided by the pixel count;
//   texture  mean gradient magnitude of I = S/3 (central differences); an
//            8-bin unsigned orientation histogram weighted by magnitude,
//            divided by (sum of magnitudes + 196 * 0.01); a 10-bin histogram
//            of rotation-invariant uniform LBP codes (8 neighbours, radius 1,
//            neighbour >= centre + 0.02), as fractions of the cell.
// Each descriptor is standardised with fixed constants (value - mu) / sigma,
// then the same 39 averaged over the 3x3 neighbourhood of cells (clamped at
// the border) are appended as context: 78 values. A fixed Gaussian matrix
// P (384 x 78), entries N(0, 1/78) drawn from Generator(kSeed), projects them:
// out[:, r, c] = P f[:, r, c]. Border pixels are clamped (edge replicate).
//
// Deterministic: every cell is reduced serially in a fixed pixel order, so
// results do not depend on threads or on the batch an image is in.
#pragma once

#include <cstdint>
#include <vector>

#include "oracle/oracle.h"

namespace auxft::oracle {

class BuiltinOracle : public Oracle {
 public:
  static constexpr int64_t kChannels = 384;
  static constexpr int64_t kPatch = 14;
  static constexpr int64_t kLocal = 39;
  static constexpr int64_t kRaw = 2 * kLocal;        // local + 3x3 context
  static constexpr uint64_t kSeed = 0x4155584654763031ull;  // "AUXFTv01"

  BuiltinOracle();
  const OracleInfo& info() const override { return info_; }
  Tensor compute(const Tensor& images) override;

  // The standardised descriptors before the projection, (B, 78, H/14, W/14).
  Tensor descriptors(const Tensor& images) const;
  // The projection matrix, (384, 78) row-major.
  const std::vector<float>& projection() const { return proj_; }

 private:
  // raw (B, 78, N) for N = gh*gw cells.
  void describe(const Tensor& images, std::vector<float>& raw) const;
  std::vector<float> proj_;
  OracleInfo info_;
};

}  // namespace auxft::oracle
