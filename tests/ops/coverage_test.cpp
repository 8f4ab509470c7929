// Fails naming every differentiable op of core/ops/ops.def that has no
// gradient-check test registered with AUXFT_GRADCHECK_COVERS.
#include <gtest/gtest.h>

#include <algorithm>
#include <string>

#include "core/ops/registry.h"
#include "tests/gradcheck/gradcheck.h"

namespace auxft {
namespace {

TEST(Coverage, EveryDifferentiableOpHasAGradcheck) {
  const auto& covered = testing::covered_ops();
  std::string missing;
  for (int i = 0; i < kNumOps; ++i) {
    const OpId id = static_cast<OpId>(i);
    if (op_kind(id) != OpKind::kDifferentiable) continue;
    if (std::find(covered.begin(), covered.end(), op_name(id)) == covered.end())
      missing += std::string(" ") + op_name(id) + " (" + op_file(id) + ")";
  }
  EXPECT_TRUE(missing.empty()) << "ops without a gradcheck spec:" << missing;
}

TEST(Coverage, RegisteredNamesExistInOpsDef) {
  for (const std::string& name : testing::covered_ops()) {
    bool found = false;
    for (int i = 0; i < kNumOps; ++i) found = found || name == op_name(static_cast<OpId>(i));
    EXPECT_TRUE(found) << "AUXFT_GRADCHECK_COVERS(\"" << name << "\") names no op in ops.def";
  }
}

}  // namespace
}  // namespace auxft
