// Class names from a yaml file.
#pragma once

#include <string>
#include <vector>

namespace auxft::data {

// Class names from a yaml file: a `names:` key (data.yaml) or the document
// itself, a list or an {id: name} map.
std::vector<std::string> read_names_yaml(const std::string& path);

}  // namespace auxft::data
