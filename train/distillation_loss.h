// The AuXFT distillation terms (spec auxft.md §2), the one place they are
// written: the training loss and validation both call these.
//   distillation_loss(R, O)  = sum_i [MSE + L1](R_i, O)   over the Translator's
//                              outputs R_1..R_n (n = 3), mean reductions, summed
//                              left to right (R_1 + R_2) + R_3 as the reference
//   mean_cosine_similarity   = mean over B, h, w of cos(a[b, :, y, x], b[b, :, y, x])
#pragma once

#include <vector>

#include "core/tensor.h"

namespace auxft::train {

// R: each [B, C, h, w], the oracle grid; oracle: [B, C, h, w]. Throws
// std::invalid_argument on an empty R.
Tensor distillation_loss(const std::vector<Tensor>& R, const Tensor& oracle);

// a, b: [B, C, h, w]; the cosine of the C-vectors (eps 1e-8 in the
// denominator), averaged over every position of the batch.
double mean_cosine_similarity(const Tensor& a, const Tensor& b);

}  // namespace auxft::train
