// data/names.h: the one class-names parser (ultralytics check_class_names
// rule: a list, or a map with ids exactly 0..N-1), for --names files and for
// data.yaml's names / coarse_names / fine_names.
#include "data/names.h"

#include <gtest/gtest.h>

#include "data/yolo_dataset.h"
#include "tests/support/data_test_util.h"

namespace auxft::data {
namespace {

using testing::fresh_dir;
using testing::write_text;

using Names = std::vector<std::string>;

TEST(Names, ListMapInAnyOrderAndDataYamlKey) {
  const auto root = fresh_dir();
  write_text(root / "list.yaml", "[cat, dog]\n");
  write_text(root / "map.yaml", "2: car\n0: person\n'1': bike\n");  // any order; a quoted id is an id
  write_text(root / "data.yaml", "train: a\nnames:\n  0: mug\n  1: 'pen: blue'\n");
  EXPECT_EQ(read_names_yaml((root / "list.yaml").string()), (Names{"cat", "dog"}));
  EXPECT_EQ(read_names_yaml((root / "map.yaml").string()), (Names{"person", "bike", "car"}));
  EXPECT_EQ(read_names_yaml((root / "data.yaml").string()), (Names{"mug", "pen: blue"}));
}

// Every error names the file, the line and (for a names node) the key.
TEST(Names, ErrorsNameFileLineAndKey) {
  const auto root = fresh_dir();
  const struct {
    const char* text;
    const char* expect;  // after "<file>"
  } cases[] = {
      {"0: a\n2: c\n", ":1: 'names': ids must be 0..N-1, 1 is missing"},
      {"names:\n  1: a\n  2: b\n", ":2: 'names': ids must be 0..N-1, 0 is missing"},
      {"0: a\nx: b\n", ":2: 'names': id 'x' is not an integer"},
      {"0: a\n-1: b\n", ":2: 'names': negative id -1"},
      {"names: [a, [b, c]]\n", ":1: 'names': a class name must be a plain value"},
      {"names: just a string\n", ":1: 'names' must be a list or a dict id: name"},
      {"just a string\n", ":1: expected a list or a map of class names"},
      {"[a, b\n", ":2: YAML syntax error"},
      {"0: a\n1: b\n'0': c\n", ":3: 'names': duplicate id 0"},
  };
  const std::string file = (root / "n.yaml").string();
  for (const auto& c : cases) {
    write_text(file, c.text);
    try {
      read_names_yaml(file);
      ADD_FAILURE() << "accepted " << c.text;
    } catch (const DataError& e) {
      EXPECT_NE(std::string(e.what()).find(file + c.expect), std::string::npos) << e.what();
    }
  }
  try {
    read_names_yaml((root / "missing.yaml").string());
    ADD_FAILURE() << "read a missing file";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find((root / "missing.yaml").string() + ": cannot open names file"),
              std::string::npos)
        << e.what();
  }
}

// data.yaml's other name lists go through the same parser and name their key.
TEST(Names, DataYamlAppliesTheRuleToEveryNamesKey) {
  const auto root = fresh_dir();
  write_text(root / "d.yaml", "train: a\nfine_names: [f0, f1]\ncoarse_names:\n  0: p\n  3: q\n");
  try {
    DataYaml::load((root / "d.yaml").string());
    ADD_FAILURE() << "accepted coarse ids 0, 3";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find((root / "d.yaml").string() +
                                         ":4: 'coarse_names': ids must be 0..N-1, 1 is missing"),
              std::string::npos)
        << e.what();
  }
  write_text(root / "ok.yaml", "train: a\nfine_names: [f0, f1]\ncoarse_names: {1: q, 0: p}\n");
  const DataYaml y = DataYaml::load((root / "ok.yaml").string());
  EXPECT_EQ(y.coarse_names, (Names{"p", "q"}));
  EXPECT_EQ(y.names, (Names{"f0", "f1"}));  // names from fine_names when absent
}

}  // namespace
}  // namespace auxft::data
