// Op identities, generated from core/ops/ops.def.
#pragma once

#include <cstdint>

namespace auxft {

enum class OpKind : int8_t { kDifferentiable, kNonDifferentiable };

enum class OpId : int16_t {
#define AUXFT_OP(id, name, kind, file) id,
#include "core/ops/ops.def"
#undef AUXFT_OP
  kCount
};

constexpr int kNumOps = static_cast<int>(OpId::kCount);
// Revisit the tables (docs/ops.md, tests/ops/) when this changes.
static_assert(kNumOps == 49, "ops.def changed: update docs/ops.md and the gradcheck specs");

const char* op_name(OpId id);
OpKind op_kind(OpId id);
const char* op_file(OpId id);

}  // namespace auxft
