// docs/ops.md must list every op of core/ops/ops.def with its file, and nothing else.
#include <gtest/gtest.h>

#include <fstream>
#include <map>
#include <regex>
#include <set>
#include <string>

#include "core/ops/registry.h"

namespace auxft {
namespace {

TEST(OpsDoc, matches_ops_def) {
  std::ifstream f(std::string(AUXFT_SOURCE_DIR) + "/docs/ops.md");
  ASSERT_TRUE(f) << "docs/ops.md missing";
  std::set<std::string> documented;
  std::string line;
  const std::regex row(R"(^\| `(\w+)` \| [^|]+ \| `([^`]+)` \|)");
  std::smatch m;
  std::map<std::string, std::string> file_of;
  while (std::getline(f, line))
    if (std::regex_search(line, m, row)) {
      documented.insert(m[1]);
      file_of[m[1]] = m[2];
    }
  for (int i = 0; i < kNumOps; ++i) {
    const OpId id = static_cast<OpId>(i);
    EXPECT_TRUE(documented.count(op_name(id))) << op_name(id) << " is missing from docs/ops.md";
    EXPECT_EQ(file_of[op_name(id)], op_file(id)) << "docs/ops.md names the wrong file for " << op_name(id);
    documented.erase(op_name(id));
  }
  for (const auto& extra : documented) ADD_FAILURE() << "docs/ops.md lists unknown op " << extra;
}

}  // namespace
}  // namespace auxft
