// interpolate(x, size, mode, align_corners): the F.interpolate-style entry
// point. Not an op of its own: it forwards to the op of the chosen mode, which
// records its own node (interpolate_area.cpp, interpolate_bilinear.cpp,
// interpolate_bicubic.cpp). align_corners is ignored for area (ops.h).
#include <string>

#include "core/ops/ops.h"

namespace auxft {

Tensor interpolate(const Tensor& x, std::array<int64_t, 2> size, InterpMode mode, bool align_corners) {
  switch (mode) {
    case InterpMode::area: return interpolate_area(x, size);
    case InterpMode::bilinear: return interpolate_bilinear(x, size, align_corners);
    case InterpMode::bicubic: return interpolate_bicubic(x, size, align_corners);
  }
  shape_error("interpolate", "unknown mode " + std::to_string(static_cast<int>(mode)) + " for x " +
                                 shape_str(x.shape()));
}

}  // namespace auxft
