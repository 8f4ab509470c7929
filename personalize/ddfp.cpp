// DDFP: box -> grid region -> per-channel pooling (see ddfp.h).
#include "personalize/ddfp.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace auxft::personalize {

PoolMode parse_pool_mode(const std::string& s) {
  if (s == "mean") return PoolMode::mean;
  if (s == "max") return PoolMode::max;
  if (s == "median") return PoolMode::median;
  if (s == "std" || s == "mean+std") return PoolMode::mean_std;
  throw std::invalid_argument("pool mode '" + s + "': expected mean, max, median or std");
}

std::string to_string(PoolMode m) {
  switch (m) {
    case PoolMode::mean: return "mean";
    case PoolMode::max: return "max";
    case PoolMode::median: return "median";
    case PoolMode::mean_std: return "std";
  }
  return "?";
}

GridRegion box_to_region(const PixelBox& box, int64_t in_h, int64_t in_w, int64_t h_f, int64_t w_f,
                         bool exclusive_end) {
  if (in_h <= 0 || in_w <= 0 || h_f <= 0 || w_f <= 0)
    throw std::invalid_argument("ddfp: input " + std::to_string(in_h) + "x" + std::to_string(in_w) + " and map " +
                                std::to_string(h_f) + "x" + std::to_string(w_f) + " must be positive");
  // The reference's scale vector, float32, with the height ratio on x (s0, s2)
  // and the width ratio on y (s1, s3).
  const float sh = static_cast<float>(static_cast<double>(h_f) / static_cast<double>(in_h));
  const float sw = static_cast<float>(static_cast<double>(w_f) / static_cast<double>(in_w));
  auto lo = [](float v) { return std::max<int64_t>(static_cast<int64_t>(std::floor(v)), 0); };
  auto hi = [](float v) { return std::max<int64_t>(static_cast<int64_t>(std::ceil(v)), 0); };
  const int64_t a0 = lo(box.x0 * sh), b0 = lo(box.y0 * sw);
  int64_t a1 = hi(box.x1 * sh), b1 = hi(box.y1 * sw);
  if (exclusive_end) {  // [start, end): the last cell is end - 1
    a1 -= 1;
    b1 -= 1;
  }
  GridRegion r;
  r.c0 = std::min(a0, w_f - 1);
  r.r0 = std::min(b0, h_f - 1);
  r.c1 = std::clamp(a1, r.c0, w_f - 1);
  r.r1 = std::clamp(b1, r.r0, h_f - 1);
  return r;
}

std::vector<float> pool_region(const float* fmap, int64_t C, int64_t h_f, int64_t w_f, const GridRegion& r,
                               PoolMode mode) {
  if (r.r0 < 0 || r.c0 < 0 || r.r1 >= h_f || r.c1 >= w_f || r.r1 < r.r0 || r.c1 < r.c0)
    throw std::invalid_argument("ddfp: region rows " + std::to_string(r.r0) + ".." + std::to_string(r.r1) +
                                " cols " + std::to_string(r.c0) + ".." + std::to_string(r.c1) + " outside map " +
                                std::to_string(h_f) + "x" + std::to_string(w_f));
  const int64_t n = r.cells();
  std::vector<float> out(mode == PoolMode::mean_std ? 2 * C : C);
  std::vector<float> cells(static_cast<size_t>(n));
  for (int64_t c = 0; c < C; ++c) {
    const float* plane = fmap + c * h_f * w_f;
    int64_t k = 0;
    for (int64_t y = r.r0; y <= r.r1; ++y)
      for (int64_t x = r.c0; x <= r.c1; ++x) cells[static_cast<size_t>(k++)] = plane[y * w_f + x];
    switch (mode) {
      case PoolMode::max: out[c] = *std::max_element(cells.begin(), cells.end()); break;
      case PoolMode::median: {
        // torch.median: the lower of the two middle values for an even count.
        auto mid = cells.begin() + (n - 1) / 2;
        std::nth_element(cells.begin(), mid, cells.end());
        out[c] = *mid;
        break;
      }
      case PoolMode::mean:
      case PoolMode::mean_std: {
        double s = 0;
        for (float v : cells) s += v;
        const double mean = s / static_cast<double>(n);
        out[c] = static_cast<float>(mean);
        if (mode == PoolMode::mean_std) {
          double ss = 0;
          for (float v : cells) ss += (v - mean) * (v - mean);
          out[C + c] = n > 1 ? static_cast<float>(std::sqrt(ss / static_cast<double>(n - 1))) : 0.0f;
        }
        break;
      }
    }
  }
  return out;
}

std::vector<float> ddfp(const float* fmap, int64_t C, int64_t h_f, int64_t w_f, int64_t in_h, int64_t in_w,
                        const PixelBox& box, PoolMode mode, bool exclusive_end) {
  return pool_region(fmap, C, h_f, w_f, box_to_region(box, in_h, in_w, h_f, w_f, exclusive_end), mode);
}

}  // namespace auxft::personalize
