// Detection-Driven Feature Pooling (auxft.md §4.2): one vector per box,
// pooled from a feature map over the grid cells the box covers.
//
// Box -> grid, exactly as the reference: s = (h_f/H, w_f/W, h_f/H, w_f/W) in
// float32 (the height ratio multiplies x0 - harmless for square maps),
// a0 = floor(x0 s0), b0 = floor(y0 s1), a1 = ceil(x1 s2), b1 = ceil(y1 s3),
// each clamped at 0; rows b0..b1 and columns a0..a1, BOTH ENDS INCLUSIVE,
// the end truncated at h_f - 1 / w_f - 1.
// Fixed, not copied (spec "Which behaviour to build"): the reference has no
// upper clamp on the start, so a box starting past the map pools nothing and
// gives NaN; here the start is clamped to the last cell too, so every box
// pools at least one cell. `exclusive_end` gives the paper's [x0, x1) rule
// (floor start, ceil end, end excluded, at least one cell).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace auxft::personalize {

enum class PoolMode { mean, max, median, mean_std };
// "mean", "max", "median", "std" / "mean+std".
PoolMode parse_pool_mode(const std::string& s);
std::string to_string(PoolMode m);

// A box (x0, y0, x1, y1) in pixels of the network input.
struct PixelBox {
  float x0 = 0, y0 = 0, x1 = 0, y1 = 0;
};

// Inclusive grid region: rows r0..r1, columns c0..c1 (never empty).
struct GridRegion {
  int64_t r0 = 0, r1 = 0, c0 = 0, c1 = 0;
  int64_t cells() const { return (r1 - r0 + 1) * (c1 - c0 + 1); }
};

// The cells of a (h_f, w_f) map, computed from an (in_h, in_w) input, that
// the box covers (see the header comment).
GridRegion box_to_region(const PixelBox& box, int64_t in_h, int64_t in_w, int64_t h_f, int64_t w_f,
                         bool exclusive_end = false);

// Per-channel reduction of a contiguous (C, h_f, w_f) float map over a region.
// mean; max; median = the lower median (torch.median); mean_std = [mean || std]
// with the unbiased std (N - 1; 0 for a single cell, where the reference gives
// NaN). Output length C, or 2C for mean_std.
std::vector<float> pool_region(const float* fmap, int64_t C, int64_t h_f, int64_t w_f, const GridRegion& r,
                               PoolMode mode);

// box_to_region + pool_region.
std::vector<float> ddfp(const float* fmap, int64_t C, int64_t h_f, int64_t w_f, int64_t in_h, int64_t in_w,
                        const PixelBox& box, PoolMode mode = PoolMode::mean, bool exclusive_end = false);

}  // namespace auxft::personalize
