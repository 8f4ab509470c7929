// Class-name lists from yaml (see data/names.h).
#include "data/names.h"

#include <yaml-cpp/yaml.h>

#include <filesystem>
#include <map>
#include <system_error>

#include "data/files.h"

namespace auxft::data {

namespace {

int64_t line_of(const YAML::Node& node) { return node.Mark().line + 1; }

std::string value_of(const YAML::Node& v, const std::string& file, const std::string& key) {
  std::string name;
  try {
    name = v.as<std::string>();
  } catch (const YAML::Exception&) {
    data_error(file, line_of(v), "'" + key + "': a class name must be a plain value");
  }
  if (static_cast<long long>(name.size()) > kMaxNameBytes)
    data_error(file, line_of(v), "'" + key + "': a class name of " + std::to_string(name.size()) +
                                     " bytes (limit " + std::to_string(kMaxNameBytes) + ")");
  return name;
}

void check_name_count(const YAML::Node& node, const std::string& file, const std::string& key) {
  if (static_cast<long long>(node.size()) > kMaxNames)
    data_error(file, line_of(node), "'" + key + "': " + std::to_string(node.size()) + " names (limit " +
                                        std::to_string(kMaxNames) + ")");
}

int id_of(const YAML::Node& k, const std::string& file, const std::string& key) {
  int id = -1;
  if (!YAML::convert<int>::decode(k, id))
    data_error(file, line_of(k), "'" + key + "': id '" + k.Scalar() + "' is not an integer");
  if (id < 0) data_error(file, line_of(k), "'" + key + "': negative id " + std::to_string(id));
  return id;
}

}  // namespace

std::vector<std::string> parse_names(const YAML::Node& node, const std::string& file, const std::string& key) {
  std::vector<std::string> names;
  if (!node) return names;
  if (node.IsSequence() || node.IsMap()) check_name_count(node, file, key);
  if (node.IsSequence()) {
    for (const auto& v : node) names.push_back(value_of(v, file, key));
    return names;
  }
  if (!node.IsMap()) data_error(file, line_of(node), "'" + key + "' must be a list or a dict id: name");
  std::map<int, std::string> by_id;
  for (const auto& kv : node) {
    const int id = id_of(kv.first, file, key);
    if (!by_id.emplace(id, value_of(kv.second, file, key)).second)
      data_error(file, line_of(kv.first), "'" + key + "': duplicate id " + std::to_string(id));
  }
  int expect = 0;
  for (const auto& [id, name] : by_id) {
    if (id != expect)
      data_error(file, line_of(node), "'" + key + "': ids must be 0..N-1, " + std::to_string(expect) + " is missing");
    names.push_back(name);
    ++expect;
  }
  return names;
}

void check_yaml_size(const std::string& path) {
  std::error_code ec;
  const auto size = std::filesystem::file_size(path, ec);
  if (!ec && size > static_cast<std::uintmax_t>(kMaxYamlBytes))
    data_error(path, 0, "yaml file of " + std::to_string(size) + " bytes (limit " + std::to_string(kMaxYamlBytes) + ")");
}

std::vector<std::string> read_names_yaml(const std::string& path) {
  check_yaml_size(path);
  YAML::Node root;
  try {
    root = YAML::LoadFile(path);
  } catch (const YAML::BadFile&) {
    data_error(path, 0, "cannot open names file");
  } catch (const YAML::Exception& e) {
    data_error(path, e.mark.line + 1, std::string("YAML syntax error: ") + e.msg);
  }
  const YAML::Node& doc = root;  // const: looking a key up must not add it
  const bool data_yaml = doc.IsMap() && doc["names"];
  if (!data_yaml && !doc.IsSequence() && !doc.IsMap())
    data_error(path, line_of(doc), "expected a list or a map of class names (or a names: key)");
  return parse_names(data_yaml ? doc["names"] : doc, path, "names");
}

}  // namespace auxft::data
