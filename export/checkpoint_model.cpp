// Checked checkpoint reading (see checkpoint_model.h).
#include "export/checkpoint_model.h"

#include <charconv>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>

#include "export/fold_bn.h"
#include "nn/yolo/yolov8_io.h"

namespace auxft::exporting {
namespace {

using Metadata = std::map<std::string, std::string>;

[[noreturn]] void bad_key(const std::string& path, const std::string& key, const std::string& value,
                          const std::string& why) {
  throw std::runtime_error(path + ": metadata " + key + " '" + value + "' " + why);
}

const std::string* find_key(const Metadata& m, const std::string& key) {
  auto it = m.find(key);
  return it == m.end() ? nullptr : &it->second;
}

// The whole string as a decimal integer in [lo, hi] (no sign tricks, no trailing text).
bool parse_bounded(const std::string& s, int64_t lo, int64_t hi, int64_t& v) {
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  return ec == std::errc() && end == s.data() + s.size() && v >= lo && v <= hi;
}

int64_t bounded_int(const Metadata& m, const std::string& key, const std::string& path, int64_t lo, int64_t hi) {
  const std::string& s = m.at(key);
  int64_t v = 0;
  if (!parse_bounded(s, lo, hi, v))
    bad_key(path, key, s, "is not an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
  return v;
}

// Class count: "nc" (trainer) and "auxft.nc" (weights files) must agree with
// each other and with the classification bias of the Detect head.
int64_t checked_nc(const nn::SafetensorsFile& f, const std::string& path) {
  int64_t nc = 0;
  std::string from;
  for (const char* key : {"nc", "auxft.nc"}) {
    if (!find_key(f.metadata, key)) continue;
    const int64_t v = bounded_int(f.metadata, key, path, 1, kMaxClasses);
    if (nc != 0 && v != nc) bad_key(path, key, f.metadata.at(key), "disagrees with " + from + " '" + std::to_string(nc) + "'");
    nc = v;
    from = key;
  }
  const std::string bias_name = "model.22.cv3.0.2.bias";
  const Tensor* bias = f.find(bias_name);
  if (nc == 0) {
    if (!bias || bias->dim() != 1 || bias->size(0) < 1 || bias->size(0) > kMaxClasses)
      throw std::runtime_error(path + ": cannot tell the class count (no nc metadata and no usable " + bias_name + ")");
    return bias->size(0);
  }
  if (bias && bias->shape() != Shape{nc})
    bad_key(path, from, std::to_string(nc), "disagrees with " + bias_name + " of shape " + shape_str(bias->shape()));
  return nc;
}

// Scale: "arch" (trainer) or "auxft.model", else the stem's width; checked
// against model.0.conv.weight's output channels.
char checked_scale(const nn::SafetensorsFile& f, const std::string& path) {
  char scale = 0;
  for (const char* key : {"arch", "auxft.model"}) {
    const std::string* v = find_key(f.metadata, key);
    if (!v) continue;
    const bool ok = v->size() == 7 && v->rfind("yolov8", 0) == 0 && std::string("nsmlx").find((*v)[6]) != std::string::npos;
    if (!ok) bad_key(path, key, *v, "is not yolov8n/s/m/l/x");
    if (scale && (*v)[6] != scale) bad_key(path, key, *v, std::string("disagrees with yolov8") + scale);
    scale = (*v)[6];
  }
  if (!scale) return nn::infer_yolov8_options(f, path).scale;  // from the tensors' shapes
  const int64_t width = nn::yolov8_channels(64, nn::yolov8_scale(scale));
  if (const Tensor* w = f.find("model.0.conv.weight"); w && (w->dim() != 4 || w->size(0) != width))
    throw std::runtime_error(path + ": model.0.conv.weight has shape " + shape_str(w->shape()) + ", but yolov8" + scale +
                             " expects " + std::to_string(width) + " output channels");
  return scale;
}

// Names: "names" (newline-separated) or "auxft.names" (JSON array or
// {"index": name}); at most nc of them.
std::vector<std::string> checked_names(const Metadata& m, int64_t nc, const std::string& path) {
  std::vector<std::string> names;
  std::string key;
  if (const std::string* v = find_key(m, "names"); v && !v->empty()) {
    key = "names";
    std::istringstream in(*v);
    for (std::string line; std::getline(in, line);) names.push_back(line);
  } else if (const std::string* j = find_key(m, "auxft.names")) {
    key = "auxft.names";
    // parse_names_json sizes the list by the largest object key: bound it first.
    const nlohmann::json parsed = nlohmann::json::parse(*j, nullptr, false);
    int64_t index = 0;
    if (parsed.is_object())
      for (auto it = parsed.begin(); it != parsed.end(); ++it)
        if (!parse_bounded(it.key(), 0, nc - 1, index))
          bad_key(path, key, it.key(), "is not a class index in [0, " + std::to_string(nc - 1) + "]");
    try {
      names = nn::parse_names_json(*j);
    } catch (const std::exception& e) {
      bad_key(path, key, j->substr(0, 80), std::string("is malformed: ") + e.what());
    }
  }
  // Fewer names than classes are allowed (the loaders name the rest class<i>); more are not.
  if (static_cast<int64_t>(names.size()) > nc)
    throw std::runtime_error(path + ": metadata " + key + " lists " + std::to_string(names.size()) + " names but nc is " +
                             std::to_string(nc));
  return names;
}

bool has_translator_tensors(const nn::SafetensorsFile& f) {
  for (const auto& kv : f.tensors)
    if (kv.first.rfind("fmap", 0) == 0) return true;
  return false;
}

std::string checked_translator(const nn::SafetensorsFile& f, const std::string& path) {
  const std::string* v = find_key(f.metadata, "translator");
  std::string variant = v ? *v : "none";
  const bool tensors = has_translator_tensors(f);
  if (variant == "none") return tensors ? "3x3" : "none";  // a reference-style file without metadata
  try {
    (void)nn::parse_translator_variant(variant);
  } catch (const std::exception& e) {
    bad_key(path, "translator", variant, e.what());
  }
  if (!tensors) {
    if (find_key(f.metadata, "format") && f.metadata.at("format") == "auxft-frozen-1") return "none";
    throw std::runtime_error(path + ": translator '" + variant + "' in the metadata but no fmap* tensors");
  }
  return variant;
}

nn::TranslatorConfig translator_config(const CheckpointInfo& info, const nn::YoloV8& yolo) {
  nn::TranslatorConfig tc;
  tc.variant = nn::parse_translator_variant(info.translator);
  tc.resample = info.resample;
  const auto ch = yolo.feature_channels();
  tc.in_channels = {ch[0], ch[1], ch[2]};
  return tc;
}

std::shared_ptr<nn::YoloV8> empty_yolo(const CheckpointInfo& info) {
  nn::YoloV8Options yo;
  yo.scale = info.scale;
  yo.nc = info.nc;
  yo.init = false;
  return std::make_shared<nn::YoloV8>(yo);
}

}  // namespace

CheckpointInfo checkpoint_info(const nn::SafetensorsFile& f, const std::string& path) {
  CheckpointInfo info;
  info.frozen = find_key(f.metadata, "format") && f.metadata.at("format") == "auxft-frozen-1";
  info.nc = checked_nc(f, path);
  info.scale = checked_scale(f, path);
  info.names = checked_names(f.metadata, info.nc, path);
  if (find_key(f.metadata, "imgsz")) {
    info.imgsz = bounded_int(f.metadata, "imgsz", path, 32, kMaxImageSize);
    if (info.imgsz % 32) bad_key(path, "imgsz", f.metadata.at("imgsz"), "is not a multiple of 32");
  }
  if (const std::string* s = find_key(f.metadata, "strides"); s && *s != "8,16,32")
    bad_key(path, "strides", *s, "is not 8,16,32 (the only YOLOv8 strides)");
  if (const std::string* r = find_key(f.metadata, "resample")) {
    try {
      info.resample = nn::parse_resample_rule(*r);
    } catch (const std::exception& e) {
      bad_key(path, "resample", *r, e.what());
    }
  }
  info.translator = checked_translator(f, path);
  return info;
}

CheckpointModel load_checkpoint_model(const nn::SafetensorsFile& f, const std::string& path) {
  CheckpointModel m;
  m.info = checkpoint_info(f, path);
  if (m.info.frozen) throw std::runtime_error(path + ": an exported (frozen) file, not a training checkpoint");
  m.yolo = empty_yolo(m.info);
  nn::NamedTensors yolo_t, tr_t;
  for (const auto& kv : f.tensors) {
    if (kv.first.rfind("model.", 0) == 0) yolo_t.push_back(kv);
    else if (kv.first.rfind("fmap", 0) == 0) tr_t.push_back(kv);
  }
  m.yolo->load_state_dict(yolo_t, nn::LoadMode::strict, path, false);
  m.yolo->eval();
  if (m.info.translator != "none") {
    m.translator = std::make_shared<nn::Translator>(translator_config(m.info, *m.yolo));
    m.translator->load_state_dict(tr_t, nn::LoadMode::strict, path, false);
    m.translator->eval();
  }
  return m;
}

std::map<std::string, Shape> expected_frozen_shapes(const CheckpointInfo& info) {
  const auto yolo = empty_yolo(info);
  nn::NamedTensors state = yolo->state_dict();
  if (info.translator != "none")
    for (auto& kv : nn::Translator(translator_config(info, *yolo)).state_dict()) state.push_back(kv);
  nn::NamedTensors kept;
  for (auto& kv : state)
    if (kv.first.find("num_batches_tracked") == std::string::npos && kv.first.find(".dfl.") == std::string::npos)
      kept.push_back(kv);
  return folded_shapes(kept);
}

void check_frozen_tensors(const nn::SafetensorsFile& f, const CheckpointInfo& info, const std::string& path) {
  std::map<std::string, Shape> want = expected_frozen_shapes(info);
  std::ostringstream problems;
  int count = 0;
  for (const auto& [name, t] : f.tensors) {
    auto it = want.find(name);
    if (it == want.end()) {
      problems << "\n  unexpected: " << name;
      ++count;
      continue;
    }
    if (t.shape() != it->second) {
      problems << "\n  shape mismatch: " << name << " expected " << shape_str(it->second) << " found " << shape_str(t.shape());
      ++count;
    }
    want.erase(it);
  }
  for (const auto& kv : want) {
    problems << "\n  missing: " << kv.first;
    ++count;
  }
  if (count)
    throw std::runtime_error(path + ": not an export of yolov8" + std::string(1, info.scale) + " (nc " +
                             std::to_string(info.nc) + ", translator " + info.translator + "): " + std::to_string(count) +
                             " problem(s)" + problems.str());
}

}  // namespace auxft::exporting
