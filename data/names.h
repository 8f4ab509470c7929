// Class names from yaml: the one parser behind data.yaml's `names:` (and the
// evaluation yamls' `coarse_names:` / `fine_names:`) and the --names files.
//
// The rule is ultralytics' check_class_names (nn/autobackend.py), which both
// its dataset check and its predictor apply: a list, or an {id: name} map whose
// ids are exactly 0..N-1 in any order ("N-class dataset requires class indices
// 0-(N-1)"). A map with a gap ({0: person, 2: car}) is an error, not a list
// with an empty name in it.
#pragma once

#include <string>
#include <vector>

namespace YAML {
class Node;
}

namespace auxft::data {

// Bounds on yaml input (issue 15): a yaml file is at most kMaxYamlBytes (checked
// before yaml-cpp reads it), a names list at most kMaxNames entries of at most
// kMaxNameBytes each.
inline constexpr long long kMaxYamlBytes = 1 << 20;
inline constexpr long long kMaxNames = 100000;
inline constexpr long long kMaxNameBytes = 1024;

// Throws DataError "file: ... (limit N)" when the file is larger than kMaxYamlBytes.
void check_yaml_size(const std::string& path);

// The names in `node` (a list or a map, see above); an absent node gives an
// empty list. Throws DataError "file:line: 'key': why" naming the bad
// id or entry.
std::vector<std::string> parse_names(const YAML::Node& node, const std::string& file, const std::string& key);

// Class names from a yaml file: its `names:` key (a data.yaml) or the document
// itself. Throws DataError naming the file (and line) when it cannot be read or
// parsed, or breaks the rule above.
std::vector<std::string> read_names_yaml(const std::string& path);

}  // namespace auxft::data
