// Load-and-compare of two safetensors files for the bit-exact resume and
// kill tests: the same tensor names in the same order and equal values. Both
// are read as f64, which is exact for f32 files, so equal means the same
// floats (-0 and +0 aside).
#pragma once

#include <gtest/gtest.h>

#include <filesystem>

#include "core/tensor.h"
#include "nn/safetensors.h"

namespace auxft::testing {

inline void expect_same_tensors(const std::filesystem::path& a, const std::filesystem::path& b) {
  const nn::SafetensorsFile fa = nn::read_safetensors(a.string(), DType::f64);
  const nn::SafetensorsFile fb = nn::read_safetensors(b.string(), DType::f64);
  ASSERT_EQ(fa.tensors.size(), fb.tensors.size()) << a << " vs " << b;
  for (size_t i = 0; i < fa.tensors.size(); ++i) {
    ASSERT_EQ(fa.tensors[i].first, fb.tensors[i].first);
    ASSERT_EQ(fa.tensors[i].second.to_vector(), fb.tensors[i].second.to_vector()) << fa.tensors[i].first << " in " << b;
  }
}

}  // namespace auxft::testing
