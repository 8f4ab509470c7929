// .npy files (NumPy format 1.0/2.0): float32, float64 and int64, little-endian,
// C order. For debugging and for exchanging reference values with the Python
// test scripts. save_npy writes a temp file and renames it into place.
#pragma once

#include <string>

#include "core/tensor.h"

namespace auxft {

void save_npy(const std::string& path, const Tensor& t);
// Throws std::runtime_error naming the file on a bad magic, an unsupported
// dtype or order, or a truncated payload.
Tensor load_npy(const std::string& path);

}  // namespace auxft
