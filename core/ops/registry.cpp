#include "core/ops/registry.h"

namespace auxft {
namespace {

struct OpInfo {
  const char* name;
  OpKind kind;
  const char* file;
};

constexpr OpInfo kOps[] = {
#define AUXFT_OP(id, name, kind, file) {name, OpKind::kind, file},
#include "core/ops/ops.def"
#undef AUXFT_OP
};
static_assert(sizeof(kOps) / sizeof(kOps[0]) == kNumOps);

}  // namespace

const char* op_name(OpId id) { return kOps[static_cast<int>(id)].name; }
OpKind op_kind(OpId id) { return kOps[static_cast<int>(id)].kind; }
const char* op_file(OpId id) { return kOps[static_cast<int>(id)].file; }

}  // namespace auxft
