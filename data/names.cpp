// Class-name lists from yaml (see data/names.h).
#include "data/names.h"

#include <stdexcept>
#include <yaml-cpp/yaml.h>

namespace auxft::data {

std::vector<std::string> read_names_yaml(const std::string& path) {
  YAML::Node root;
  try {
    root = YAML::LoadFile(path);
  } catch (const std::exception& e) {
    throw std::runtime_error("names file " + path + ": " + e.what());
  }
  const YAML::Node n = root.IsMap() && root["names"] ? root["names"] : root;
  std::vector<std::string> names;
  try {
    if (n.IsSequence()) {
      for (const auto& v : n) names.push_back(v.as<std::string>());
    } else if (n.IsMap()) {
      for (const auto& kv : n) {
        const int id = kv.first.as<int>();
        if (id < 0) throw std::runtime_error("negative class id");
        if (static_cast<size_t>(id) >= names.size()) names.resize(static_cast<size_t>(id) + 1);
        names[static_cast<size_t>(id)] = kv.second.as<std::string>();
      }
    } else {
      throw std::runtime_error("expected a list or a map of class names (or a names: key)");
    }
  } catch (const YAML::Exception& e) {
    throw std::runtime_error("names file " + path + ": " + e.what());
  } catch (const std::runtime_error& e) {
    throw std::runtime_error("names file " + path + ": " + e.what());
  }
  return names;
}

}  // namespace auxft::data
