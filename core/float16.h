// IEEE 754 binary16 ("half") and bfloat16 conversions, by Eigen's half and
// bfloat16 types (F16C instructions when compiled for a CPU that has them,
// Eigen's exact software path otherwise). float_to_half rounds to nearest,
// ties to even, keeps subnormals, maps |x| beyond the half range to +-inf and
// NaN to a NaN; half_to_float and bf16_to_float are exact. Used by the oracle
// feature cache (float16 storage) and the weight readers (safetensors F16 and
// BF16, torch Half/BFloat16 storages).
#pragma once

#include <Eigen/Core>
#include <cstdint>

namespace auxft::core {

inline uint16_t float_to_half(float f) { return Eigen::numext::bit_cast<uint16_t>(Eigen::half(f)); }

inline float half_to_float(uint16_t h) { return static_cast<float>(Eigen::numext::bit_cast<Eigen::half>(h)); }

inline float bf16_to_float(uint16_t b) { return static_cast<float>(Eigen::numext::bit_cast<Eigen::bfloat16>(b)); }

}  // namespace auxft::core
