#include "datasets/convert_common.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cstdio>

#include "data/yolo_dataset.h"
#include "datasets/convert_output.h"
#include "datasets/remap.h"
#include "util/atomic_file.h"
#include "util/progress.h"

namespace auxft::datasets {

using data::data_error;

namespace {

uint64_t splitmix_step(uint64_t& state) {
  uint64_t z = (state += 0x9E3779B97F4A7C15ull);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

uint64_t mix(uint64_t a, uint64_t b) {
  uint64_t s = a ^ (b * 0xD1B54A32D192ED03ull);
  return splitmix_step(s);
}

// Uniform in [0, n) by rejection, so the draw is the same on every platform
// (std::uniform_int_distribution is implementation-defined).
uint64_t below(uint64_t& state, uint64_t n) {
  const uint64_t threshold = (0 - n) % n;  // 2^64 mod n
  for (;;) {
    const uint64_t r = splitmix_step(state);
    if (r >= threshold) return r % n;
  }
}

void emit_names(YAML::Emitter& y, const char* key, const std::vector<std::string>& names) {
  y << YAML::Key << key << YAML::Value << YAML::BeginMap;
  for (size_t i = 0; i < names.size(); ++i) y << YAML::Key << i << YAML::Value << YAML::DoubleQuoted << names[i];
  y << YAML::EndMap;
}

}  // namespace

std::string hash_file_fnv(const fs::path& path) {
  uint64_t h = 1469598103934665603ull;
  for (unsigned char c : data::read_text_file(path)) h = (h ^ c) * 1099511628211ull;
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(h));
  return buf;
}

EvalMeta load_eval_meta(const std::string& meta_path, const std::string& table_name) {
  const std::string file = meta_path.empty() ? find_table(table_name) : meta_path;
  const data::DataYaml y = data::DataYaml::load(file);
  if (y.fine_names.empty()) data_error(file, 0, "the meta yaml has no 'fine_names'");
  if (y.coarse_names.empty()) data_error(file, 0, "the meta yaml has no 'coarse_names'");
  if (y.idmap.empty()) data_error(file, 0, "the meta yaml has no 'idmap' (fine id -> coarse id)");
  EvalMeta m;
  m.file = file;
  m.hash = hash_file_fnv(file);
  m.coarse_names = y.coarse_names;
  m.fine_names = y.fine_names;
  m.idmap = y.idmap_vector();
  return m;
}

std::string eval_meta_yaml(const EvalMeta& meta, const std::string& comment, const std::string& images_rel) {
  YAML::Emitter y;
  y << YAML::Comment(comment);
  y << YAML::BeginMap;
  y << YAML::Key << "train" << YAML::Value << images_rel << YAML::Key << "val" << YAML::Value << images_rel;
  emit_names(y, "names", meta.fine_names);
  emit_names(y, "coarse_names", meta.coarse_names);
  emit_names(y, "fine_names", meta.fine_names);
  y << YAML::Key << "idmap" << YAML::Value << YAML::BeginMap;
  for (size_t f = 0; f < meta.idmap.size(); ++f)
    if (meta.idmap[f] >= 0) y << YAML::Key << f << YAML::Value << meta.idmap[f];
  y << YAML::EndMap << YAML::EndMap;
  if (!y.good()) throw data::DataError("data.yaml: cannot emit YAML: " + y.GetLastError());
  return std::string(y.c_str()) + "\n";
}

std::string yolo_row(int cls, int x0, int y0, int x1, int y1, int width, int height) {
  char buf[128];
  std::snprintf(buf, sizeof buf, "%d %.6f %.6f %.6f %.6f\n", cls, 0.5 * (x0 + x1) / width, 0.5 * (y0 + y1) / height,
                static_cast<double>(x1 - x0) / width, static_cast<double>(y1 - y0) / height);
  return buf;
}

EpisodeDraw draw_episode(uint64_t seed, int shots, int episode, int fine, size_t n, size_t queries) {
  uint64_t state = mix(mix(mix(mix(0, seed), static_cast<uint64_t>(shots)), static_cast<uint64_t>(episode)),
                       static_cast<uint64_t>(fine));
  const size_t s = std::min(static_cast<size_t>(shots), n);
  const size_t q = queries == 0 ? n - s : std::min(queries, n - s);
  std::vector<size_t> order(n);
  for (size_t i = 0; i < n; ++i) order[i] = i;
  for (size_t i = 0; i < s + q; ++i) std::swap(order[i], order[i + below(state, n - i)]);
  EpisodeDraw d;
  d.support.assign(order.begin(), order.begin() + static_cast<std::ptrdiff_t>(s));
  d.query.assign(order.begin() + static_cast<std::ptrdiff_t>(s), order.begin() + static_cast<std::ptrdiff_t>(s + q));
  std::sort(d.support.begin(), d.support.end());
  std::sort(d.query.begin(), d.query.end());
  return d;
}

std::string episodes_json(const std::vector<std::pair<std::vector<std::string>, std::vector<std::string>>>& episodes) {
  nlohmann::ordered_json j = nlohmann::ordered_json::array();
  for (const auto& [train, val] : episodes) j.push_back({{"train", train}, {"val", val}});
  return j.dump(1) + "\n";
}

ConvertWriteStats write_plan(const fs::path& out, const std::string& tool, const nlohmann::json& inputs, bool replace,
                             const ConvertPlan& plan, data::PlaceMode place, bool quiet) {
  ConvertOutput output = ConvertOutput::claim(out, tool, inputs, replace);
  std::vector<std::string> rels;
  for (const auto& im : plan.images) rels.push_back(im.rel);
  for (const auto& [rel, bytes] : plan.texts) rels.push_back(rel);
  output.own(rels);

  ConvertWriteStats st;
  {
    Progress bar(tool + " images", static_cast<int64_t>(plan.images.size()), "", quiet ? nullptr : stderr);
    for (const auto& im : plan.images) {
      switch (data::place_file(im.src, out / im.rel, place)) {
        case data::Placed::kExisting: ++st.existing; break;
        case data::Placed::kLinked: ++st.linked; ++st.files_written; break;
        case data::Placed::kCopied: ++st.copied; ++st.files_written; break;
      }
      bar.advance();
    }
  }
  for (const auto& [rel, bytes] : plan.texts)
    if (util::write_file_if_changed(out / rel, bytes)) ++st.files_written;
  output.settle(rels);
  st.output_state = output_state_name(output.state());
  st.files_removed = output.files_removed();
  return st;
}

}  // namespace auxft::datasets
