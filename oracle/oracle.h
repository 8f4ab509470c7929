// Oracle: a frozen feature extractor whose patch features the Translator
// learns to predict (auxft.md §1.3), computed once per image by
// `auxft cache-oracle` into the feature cache (oracle/oracle_cache.h).
//
// Implementations (docs/oracle.md):
//   "dinov2-vits14"       DINOv2 ViT-S/14, x_prenorm patch tokens of the
//                         ImageNet-normalised image: the reference's training target;
//   "dinov2-vits14-eval"  DINOv2 ViT-S/14, x_norm_patchtokens of x/255 without
//                         normalisation: what the reference's evaluation oracles use;
//   "builtin"             a fixed, weight-free colour/texture descriptor
//                         (oracle/oracle_builtin.h), so the pipeline runs without a checkpoint.
//
// Contract of compute(): images (B,3,H,W) float32 RGB in [0,1] (x/255, the
// tensor the detector sees), H and W positive multiples of patch; returns
// (B, channels, H/patch, W/patch) float32, a pure function of the input (the
// same bytes in give the same bytes out, whatever the batch composition or
// thread count). The oracle applies its own input normalisation.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/tensor.h"

namespace auxft::oracle {

struct OracleInfo {
  std::string name;           // as accepted by make_oracle
  std::string weights_hash;   // "sha256:<hex>" of the weights file, or of the built-in's parameters
  int64_t channels = 0;
  int64_t patch = 0;
  std::string normalisation;  // "imagenet": (x - mean)/std; "unit": x as given (x/255)
  std::string output;         // which features: "x_prenorm_patchtokens", "x_norm_patchtokens", "builtin-v2"
};

class Oracle {
 public:
  virtual ~Oracle() = default;
  virtual const OracleInfo& info() const = 0;
  virtual Tensor compute(const Tensor& images) = 0;
};

// The names make_oracle accepts.
std::vector<std::string> oracle_names();

// Builds an oracle by name. DINOv2 ones need `weights`, a safetensors file
// with torch-hub or Hugging Face names (scripts/convert_dinov2.py makes one
// from the official .pth); the built-in ignores it. Throws
// std::invalid_argument naming the choices on an unknown name or missing weights.
std::unique_ptr<Oracle> make_oracle(const std::string& name, const std::string& weights = "");

// Throws std::invalid_argument "oracle <name>: ..." unless images is a
// float32 (B,3,H,W) batch with H, W positive multiples of patch.
void check_oracle_input(const OracleInfo& info, const Tensor& images);

}  // namespace auxft::oracle
