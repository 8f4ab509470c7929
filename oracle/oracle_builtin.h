// The built-in oracle ("builtin"): a fixed, weight-free descriptor of colour
// and texture on DINOv2's grid (one 384-d vector per 14x14 patch), so that
// cache-oracle, Translator training and personalization run on a fresh
// machine without a checkpoint. Full definition and rationale: docs/oracle.md.
//
// Version 2 (changed after the first headroom measurement, docs/oracle.md).
// Per 14x14 cell of the RGB image x in [0,1], 53 local descriptors; with
// I = (R+G+B)/3, m = mean I over the cell + 0.02, B_r = mean of I over the
// (2r+1)^2 window clipped to the image:
//   colour   mean chromaticity r, g (e = 0.01) and their std; log m; std of
//            R, G, B / m; mean and std of O1 = (R-G)/sqrt2, O2 = (R+G-2B)/sqrt6
//            over m; an 8-bin hue histogram weighted by the chroma, divided
//            by (sum of chroma + 196 * 0.01 m)  -- all gain-invariant but log m;
//   texture  mean gradient magnitude / m at two scales (central differences
//            of B_1, and of B_3 with step 3) and their two 8-bin unsigned
//            orientation histograms, each divided by (sum of magnitudes +
//            196 * 0.01 m); band energies mean |B_1 - B_r| / m, r = 3, 6, 12,
//            and the ratios E_3 / E_12, E_6 / E_12; a 10-bin histogram of
//            rotation-invariant uniform LBP codes on B_1 (8 neighbours at
//            radius 2, neighbour >= centre * 1.04 + 0.01), as fractions.
// Each descriptor is standardised with fixed constants (value - mu) / sigma,
// then the same 53 averaged over the 3x3 neighbourhood of cells (clamped at
// the border) are appended as context: 106 values. A fixed Gaussian matrix
// P (384 x 106), entries N(0, 1/106) drawn from Generator(kSeed), projects
// them: out[:, r, c] = P f[:, r, c]. Reads outside the image clamp to the edge.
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
  static constexpr int64_t kLocal = 53;
  // The two orientation histograms (8 bins each) in the local descriptors;
  // the context copies follow at + kLocal (oracle/builtin_mirror.cpp).
  static constexpr int kOriFirst = 22, kOri2First = 30, kOriBins = 8;
  static constexpr int64_t kRaw = 2 * kLocal;        // local + 3x3 context
  static constexpr uint64_t kSeed = 0x4155584654763031ull;  // "AUXFTv01"

  BuiltinOracle();
  const OracleInfo& info() const override { return info_; }
  Tensor compute(const Tensor& images) override;

  // The standardised descriptors before the projection, (B, 106, H/14, W/14).
  Tensor descriptors(const Tensor& images) const;
  // The projection matrix, (384, 106) row-major.
  const std::vector<float>& projection() const { return proj_; }

 private:
  // raw (B, kRaw, N) for N = gh*gw cells.
  void describe(const Tensor& images, std::vector<float>& raw) const;
  std::vector<float> proj_;
  OracleInfo info_;
};

}  // namespace auxft::oracle
