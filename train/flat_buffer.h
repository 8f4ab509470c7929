// One allocation holding many tensors (llm.c keeps all parameters in one
// block and all gradients in another): each tensor is a contiguous view at
// a 64-byte aligned place, so a caller can keep per-tensor handles while the
// memory is one range. Tensors of different dtypes may share the buffer.
#pragma once

#include <cstdint>
#include <vector>

#include "core/tensor.h"

namespace auxft::train {

struct FlatSpec {
  Shape shape;
  DType dtype = DType::f32;
};

// Views over one zero-filled allocation, in the order of `specs`.
std::vector<Tensor> make_flat_views(const std::vector<FlatSpec>& specs);

}  // namespace auxft::train
