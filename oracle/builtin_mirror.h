// The exact horizontal mirror of a built-in oracle target (docs/oracle.md,
// "Mirroring a cached target"): what the loader serves for a flipped image
// when the targets come from a built-in-oracle cache.
//
// Mirroring the image maps cell (r, c) to (r, w-1-c) and leaves every
// built-in descriptor of the cell unchanged except the unsigned gradient
// orientations: an angle phi becomes pi - phi, so the soft-binned orientation
// bin k (centre (k + 0.5) pi/8) becomes bin 7-k, in both histograms (two
// scales), local and context copy. A target is T = P f with P (384 x 106) of
// full column rank, so
// f = P^+ T and the target of the mirrored image is
//   mirror(T) = P Pi P^+ hflip(T) = hflip(T) + P_S (P^+_{pi(S)} - P^+_S) hflip(T),
// S the 32 orientation descriptors: a rank-32 correction of the flipped map,
// computed in double.
#pragma once

#include <vector>

#include "core/tensor.h"
#include "oracle/oracle.h"

namespace auxft::oracle {

// The descriptors of a mirrored cell: mirrored f[i] = f[perm[i]] (106 entries).
std::vector<int> builtin_mirror_permutation();

class BuiltinMirror {
 public:
  // projection: the built-in oracle's P, (384 x 106) row-major. perm: the
  // descriptor permutation (a test passes a wrong one to see it fail).
  explicit BuiltinMirror(const std::vector<float>& projection, const std::vector<int>& perm = builtin_mirror_permutation());
  // target [C, h, w] or [B, C, h, w] (C = 384, any float dtype) -> the target
  // of the horizontally mirrored image, float32 contiguous.
  Tensor mirror(const Tensor& target) const;

 private:
  int64_t channels_ = 0;
  std::vector<int> moved_;  // the descriptors perm moves (S)
  std::vector<double> ps_;  // P[:, S], channels x |S|
  std::vector<double> d_;   // P^+[perm(S)] - P^+[S], |S| x channels
};

// True when targets of this oracle can be mirrored exactly: the built-in
// oracle with this build's projection and constants (its weights hash).
bool has_exact_mirror(const OracleInfo& info);
// The mirror of this build's built-in oracle (built once, thread-safe to use).
const BuiltinMirror& builtin_mirror();

}  // namespace auxft::oracle
