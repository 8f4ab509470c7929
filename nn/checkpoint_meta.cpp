// Reading and writing the typed metadata of a model file (see checkpoint_meta.h).
#include "nn/checkpoint_meta.h"

#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>

#include "nn/checkpoint_read.h"
#include "nn/yolo/yolov8.h"
#include "util/parse.h"

namespace auxft::nn {
namespace {

using namespace ckpt;
using ckpt_read::bad_key;
using ckpt_read::MetaReader;
using ckpt_read::parse_bounded;

// The format names of the model kinds, newest version first.
struct KnownFormat {
  const char* name;
  CheckpointKind kind;
  int newest;
};
constexpr KnownFormat kModelFormats[] = {{kWeightsFormat, CheckpointKind::weights, kWeightsVersion},
                                         {kCheckpointFormat, CheckpointKind::trained, kCheckpointVersion},
                                         {kFrozenFormat, CheckpointKind::frozen, kFrozenVersion}};

std::string known_formats() {
  std::string s;
  for (const auto& f : kModelFormats)
    for (int v = 1; v <= f.newest; ++v) s += (s.empty() ? "" : ", ") + format_name(f.kind, v);
  return s;
}

void read_format(const MetaReader& r, CheckpointMeta& c) {
  const std::string* v = r.find(kFormat);
  c.kind = CheckpointKind::weights;
  c.version = 0;  // no format (hand-made, converted) or a foreign one ("pt"): weights of no version
  if (!v || v->rfind(kFormatNamespace, 0) != 0) return;
  for (const auto& f : kModelFormats) {
    const std::string stem = std::string(f.name) + "-";
    int64_t version = 0;
    if (v->rfind(stem, 0) != 0 || !parse_bounded(v->substr(stem.size()), 1, f.newest, version)) continue;
    c.kind = f.kind;
    c.version = static_cast<int>(version);
    return;
  }
  if (v->rfind(std::string(kTrainingStateFormat) + "-", 0) == 0)
    bad_key(r.path, kFormat, *v, "is a training state (resume reads it), not a model file");
  bad_key(r.path, kFormat, *v, "is not a format this build reads (" + known_formats() + ")");
}

// "nc" and "auxft.nc" must agree; 0 when neither is there.
int64_t read_nc(const MetaReader& r) {
  int64_t nc = 0;
  std::string from;
  for (const char* key : {kNc, kAuxftNc}) {
    if (!r.find(key)) continue;
    const int64_t v = r.bounded_int(key, 1, kMaxClasses);
    if (nc != 0 && v != nc) bad_key(r.path, key, r.at(key), "disagrees with " + from + " '" + std::to_string(nc) + "'");
    nc = v;
    from = key;
  }
  return nc;
}

// "arch" and "auxft.model" must agree; 0 when neither is there.
char read_scale(const MetaReader& r) {
  char scale = 0;
  for (const char* key : {kArch, kAuxftModel}) {
    const std::string* v = r.find(key);
    if (!v) continue;
    const bool ok = v->size() == 7 && v->rfind("yolov8", 0) == 0 && std::string("nsmlx").find((*v)[6]) != std::string::npos;
    if (!ok) bad_key(r.path, key, *v, "is not yolov8n/s/m/l/x");
    if (scale && (*v)[6] != scale) bad_key(r.path, key, *v, std::string("disagrees with yolov8") + scale);
    scale = (*v)[6];
  }
  return scale;
}

// auxft.names, bounded before parse_names_json sizes the list by its largest object key.
std::vector<std::string> read_names_json(const MetaReader& r, int64_t nc) {
  const std::string& text = r.at(kAuxftNames);
  const int64_t top = (nc > 0 ? nc : kMaxClasses) - 1;
  const nlohmann::json parsed = nlohmann::json::parse(text, nullptr, false);
  int64_t index = 0;
  if (parsed.is_object())
    for (auto it = parsed.begin(); it != parsed.end(); ++it)
      if (!parse_bounded(it.key(), 0, top, index))
        bad_key(r.path, kAuxftNames, it.key(), "is not a class index in [0, " + std::to_string(top) + "]");
  try {
    return parse_names_json(text);
  } catch (const std::exception& e) {
    bad_key(r.path, kAuxftNames, text.substr(0, 80), std::string("is malformed: ") + e.what());
  }
}

// "names" (newline-separated) when not empty, else auxft.names; auxft.names is checked either way.
std::vector<std::string> read_names(const MetaReader& r, int64_t nc) {
  std::vector<std::string> names;
  if (r.find(kAuxftNames)) names = read_names_json(r, nc);
  if (const std::string* v = r.find(kNames); v && !v->empty()) {
    names.clear();
    std::istringstream in(*v);
    for (std::string line; std::getline(in, line);) names.push_back(line);
  }
  constexpr size_t kMaxNameBytes = 256;  // a class name, not a payload (issue 15)
  for (size_t i = 0; i < names.size(); ++i)
    if (names[i].size() > kMaxNameBytes)
      bad_key(r.path, r.find(kNames) && !r.find(kNames)->empty() ? kNames : kAuxftNames, names[i].substr(0, 40) + "...",
              "has a name of " + std::to_string(names[i].size()) + " bytes (class " + std::to_string(i) +
                  "): at most " + std::to_string(kMaxNameBytes));
  return names;
}

// Fewer names than classes are allowed (the loaders name the rest class<i>); more are not.
void check_names_fit(const MetaReader& r, const CheckpointMeta& c) {
  if (static_cast<int64_t>(c.names.size()) <= c.nc) return;
  const std::string* plain = r.find(kNames);
  const std::string key = plain && !plain->empty() ? kNames : kAuxftNames;
  throw std::runtime_error(r.path + ": metadata " + key + " lists " + std::to_string(c.names.size()) +
                           " names but nc is " + std::to_string(c.nc));
}

void read_model_fields(const MetaReader& r, CheckpointMeta& c) {
  if (r.find(kImgsz)) {
    c.imgsz = r.bounded_int(kImgsz, 32, kMaxImageSize);
    if (c.imgsz % 32) bad_key(r.path, kImgsz, r.at(kImgsz), "is not a multiple of 32");
  }
  if (const std::string* s = r.find(kStrides); s && *s != kStrideList)
    bad_key(r.path, kStrides, *s, std::string("is not ") + kStrideList + " (the only YOLOv8 strides)");
  if (const std::string* t = r.find(kTranslator)) {
    if (*t != "none") r.parsed(kTranslator, [](const std::string& s) { return parse_translator_variant(s); });
    c.translator = *t;
  }
  if (r.find(kResample)) c.resample = r.parsed(kResample, [](const std::string& s) { return parse_resample_rule(s); });
  c.oracle = {r.str_or(kOracle), r.str_or(kOracleCache), r.str_or(kOracleWeightsHash)};
  c.source = c.kind == CheckpointKind::frozen ? r.str_or(kSource) : r.str_or(kAuxftSource);
  c.source_sha256 = r.str_or(kSourceSha256);
  if (r.find(kEpoch)) c.epoch = r.bounded_int(kEpoch, 0, int64_t{1} << 40);
}

// What each kind of file has always stated.
void require_kind_fields(const MetaReader& r, const CheckpointMeta& c) {
  if (c.kind == CheckpointKind::weights) return;
  const std::string what = "(every " + format_name(c.kind, c.version) + " file states it)";
  if (!c.scale) r.missing(std::string(kArch) + " or " + kAuxftModel, what);
  if (!c.nc) r.missing(std::string(kNc) + " or " + kAuxftNc, what);
  if (c.kind == CheckpointKind::frozen && !c.imgsz) r.missing(kImgsz, what);
}

// --- Checks against the tensors ---

int64_t resolved_nc(const CheckpointMeta& c, const MetaReader& r, const SafetensorsFile& f) {
  const Tensor* bias = f.find(kClassBiasName);
  if (c.nc == 0) {
    if (!bias || bias->dim() != 1 || bias->size(0) < 1 || bias->size(0) > kMaxClasses)
      throw std::runtime_error(r.path + ": cannot tell the class count (no nc metadata and no usable " + kClassBiasName + ")");
    return bias->size(0);
  }
  if (bias && bias->shape() != Shape{c.nc})
    bad_key(r.path, r.find(kAuxftNc) ? kAuxftNc : kNc, std::to_string(c.nc),
            std::string("disagrees with ") + kClassBiasName + " of shape " + shape_str(bias->shape()));
  return c.nc;
}

char scale_of_stem(const SafetensorsFile& f, const std::string& path) {
  const Tensor* w = f.find(kStemWeightName);
  if (!w || w->dim() != 4)
    throw std::runtime_error(path + ": not a YOLOv8 state dict (no " + kStemWeightName + " and no " + kAuxftModel +
                             " metadata)");
  for (char s : {'n', 's', 'm', 'l', 'x'})
    if (yolov8_channels(64, yolov8_scale(s)) == w->size(0)) return s;
  throw std::runtime_error(path + ": " + kStemWeightName + " has " + std::to_string(w->size(0)) +
                           " channels, which matches no YOLOv8 scale");
}

char resolved_scale(const CheckpointMeta& c, const SafetensorsFile& f, const std::string& path) {
  if (!c.scale) return scale_of_stem(f, path);
  const int64_t width = yolov8_channels(64, yolov8_scale(c.scale));
  if (const Tensor* w = f.find(kStemWeightName); w && (w->dim() != 4 || w->size(0) != width))
    throw std::runtime_error(path + ": " + kStemWeightName + " has shape " + shape_str(w->shape()) + ", but yolov8" +
                             c.scale + " expects " + std::to_string(width) + " output channels");
  return c.scale;
}

bool has_translator_tensors(const SafetensorsFile& f) {
  for (const auto& kv : f.tensors)
    if (has_prefix(kv.first, kTranslatorPrefix)) return true;
  return false;
}

std::string resolved_translator(const CheckpointMeta& c, const SafetensorsFile& f, const std::string& path) {
  const bool tensors = has_translator_tensors(f);
  if (c.translator.empty() || c.translator == "none") return tensors ? "3x3" : "none";  // a reference-style file
  if (tensors) return c.translator;
  if (c.is_frozen()) return "none";
  throw std::runtime_error(path + ": translator '" + c.translator + "' in the metadata but no " + kTranslatorPrefix +
                           "* tensors");
}

void put_weights_keys(const CheckpointMeta& c, MetadataMap& m) {
  m[kAuxftModel] = c.arch();
  m[kAuxftNc] = std::to_string(c.nc);
  // replace: names from the newline-separated "names" key may hold bytes that are not UTF-8,
  // on which dump() throws (fuzz_checkpoint_meta); "names" keeps them exact and is read first.
  if (!c.names.empty())
    m[kAuxftNames] = nlohmann::json(c.names).dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
  if (!c.source.empty()) m[kAuxftSource] = c.source;
}

std::string joined_names(const std::vector<std::string>& names) {
  std::string s;
  for (size_t i = 0; i < names.size(); ++i) s += (i ? "\n" : "") + names[i];
  return s;
}

// The keys training checkpoints and exports both write.
void put_model_keys(const CheckpointMeta& c, MetadataMap& m) {
  m[kFormat] = format_name(c.kind, current_version(c.kind));
  m[kNames] = joined_names(c.names);
  m[kImgsz] = std::to_string(c.imgsz);
  m[kStrides] = kStrideList;
  m[kTranslator] = c.translator.empty() ? "none" : c.translator;
  m[kResample] = to_string(c.resample);
}

}  // namespace

int current_version(CheckpointKind kind) {
  return kind == CheckpointKind::weights   ? kWeightsVersion
         : kind == CheckpointKind::trained ? kCheckpointVersion
         : kind == CheckpointKind::frozen  ? kFrozenVersion
                                           : kTrainingStateVersion;
}

std::string format_name(CheckpointKind kind, int version) {
  if (kind == CheckpointKind::weights && version == 0) return "";
  const char* name = kind == CheckpointKind::weights   ? kWeightsFormat
                     : kind == CheckpointKind::trained ? kCheckpointFormat
                     : kind == CheckpointKind::frozen  ? kFrozenFormat
                                                       : kTrainingStateFormat;
  return std::string(name) + "-" + std::to_string(version);
}

CheckpointMeta CheckpointMeta::from_map(const MetadataMap& m, const std::string& path) {
  const MetaReader r{m, path};
  CheckpointMeta c;
  read_format(r, c);
  c.nc = read_nc(r);
  c.scale = read_scale(r);
  c.names = read_names(r, c.nc);
  if (c.nc > 0) check_names_fit(r, c);
  read_model_fields(r, c);
  require_kind_fields(r, c);
  return c;
}

CheckpointMeta CheckpointMeta::from_file(const SafetensorsFile& f, const std::string& path) {
  CheckpointMeta c = from_map(f.metadata, path);
  const MetaReader r{f.metadata, path};
  c.nc = resolved_nc(c, r, f);
  c.scale = resolved_scale(c, f, path);
  check_names_fit(r, c);
  c.translator = resolved_translator(c, f, path);
  return c;
}

MetadataMap CheckpointMeta::to_map() const {
  MetadataMap m;
  switch (kind) {
    case CheckpointKind::weights:
      put_weights_keys(*this, m);
      m[kFormat] = format_name(kind, current_version(kind));
      break;
    case CheckpointKind::trained:
      put_weights_keys(*this, m);
      put_model_keys(*this, m);
      m[kOracleCache] = oracle.cache;
      m[kEpoch] = std::to_string(epoch);
      break;
    case CheckpointKind::frozen:
      put_model_keys(*this, m);
      m[kArch] = arch();
      m[kNc] = std::to_string(nc);
      m[kOracle] = oracle.name;
      if (!oracle.cache.empty()) {  // the cache's manifest was read: its hash too
        m[kOracleCache] = oracle.cache;
        m[kOracleWeightsHash] = oracle.weights_hash;
      }
      m[kSource] = source;
      m[kSourceSha256] = source_sha256;
      break;
    case CheckpointKind::training_state:
      throw std::logic_error("CheckpointMeta::to_map: a training state has its own metadata (TrainingStateMeta)");
  }
  return m;
}

// The largest class id an auxft.names object may use (far above any real class count).
constexpr int64_t kMaxNamesId = 999999;

std::vector<std::string> parse_names_json(const std::string& text) {
  const nlohmann::json j = nlohmann::json::parse(text, nullptr, false);
  std::vector<std::string> names;
  if (j.is_array()) {
    for (const auto& v : j) names.push_back(v.is_string() ? v.get<std::string>() : v.dump());
  } else if (j.is_object()) {
    for (auto it = j.begin(); it != j.end(); ++it) {
      // Bounded: {"99999999999": "x"} would otherwise resize the list to 10^11 names.
      // A bad key is bad data: std::runtime_error, like every other rejection here.
      size_t id = 0;
      try {
        id = static_cast<size_t>(util::parse_int64_in(it.key(), 0, kMaxNamesId, "auxft.names: class id"));
      } catch (const std::logic_error& e) {  // parse_int64_in: invalid_argument, out_of_range
        throw std::runtime_error(e.what());
      }
      if (id >= names.size()) names.resize(id + 1);
      names[id] = it.value().is_string() ? it.value().get<std::string>() : it.value().dump();
    }
  } else {
    throw std::runtime_error("auxft.names is neither a JSON array nor an object");
  }
  return names;
}

}  // namespace auxft::nn
