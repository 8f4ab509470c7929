// YOLOv8 weights files (see nn/yolo/yolov8_io.h).
#include "nn/yolo/yolov8_io.h"

#include <nlohmann/json.hpp>
#include <stdexcept>

#include "util/parse.h"

namespace auxft::nn {

YoloV8Options infer_yolov8_options(const SafetensorsFile& f, const std::string& path) {
  YoloV8Options o;
  o.init = false;
  bool have_scale = false, have_nc = false;
  if (auto it = f.metadata.find("auxft.model"); it != f.metadata.end()) {
    const std::string& m = it->second;
    if (m.size() != 7 || m.rfind("yolov8", 0) != 0)
      throw std::runtime_error(path + ": auxft.model '" + m + "' is not yolov8n/s/m/l/x");
    o.scale = m[6];
    yolov8_scale(o.scale);  // validates the letter
    have_scale = true;
  }
  if (auto it = f.metadata.find("auxft.nc"); it != f.metadata.end()) {
    try {
      o.nc = std::stoll(it->second);
    } catch (const std::exception&) {
      throw std::runtime_error(path + ": auxft.nc '" + it->second + "' is not a number");
    }
    // Bounded before the Detect head is sized from it (10000: export/checkpoint_model.h's kMaxClasses).
    if (o.nc > 10000) throw std::runtime_error(path + ": auxft.nc '" + it->second + "' is above 10000 classes");
    have_nc = o.nc > 0;
  }
  if (!have_scale) {
    const Tensor* w = f.find("model.0.conv.weight");
    if (!w || w->dim() != 4)
      throw std::runtime_error(path + ": not a YOLOv8 state dict (no model.0.conv.weight and no auxft.model metadata)");
    for (char s : {'n', 's', 'm', 'l', 'x'})
      if (yolov8_channels(64, yolov8_scale(s)) == w->size(0)) {
        o.scale = s;
        have_scale = true;
      }
    if (!have_scale)
      throw std::runtime_error(path + ": model.0.conv.weight has " + std::to_string(w->size(0)) +
                               " channels, which matches no YOLOv8 scale");
  }
  if (!have_nc) {
    const Tensor* b = f.find("model.22.cv3.0.2.bias");
    if (!b || b->dim() != 1) throw std::runtime_error(path + ": cannot tell the class count (no model.22.cv3.0.2.bias)");
    o.nc = b->size(0);
  }
  return o;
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
      const auto id = static_cast<size_t>(util::parse_int64_in(it.key(), 0, kMaxNamesId, "auxft.names: class id"));
      if (id >= names.size()) names.resize(id + 1);
      names[id] = it.value().is_string() ? it.value().get<std::string>() : it.value().dump();
    }
  } else {
    throw std::runtime_error("auxft.names is neither a JSON array nor an object");
  }
  return names;
}

LoadedYoloV8 load_yolov8(const std::string& path, LoadMode mode) {
  SafetensorsFile f = read_safetensors(path);
  const YoloV8Options o = infer_yolov8_options(f, path);
  LoadedYoloV8 out;
  out.model = std::make_shared<YoloV8>(o);
  // Training checkpoints also hold the Translator ("fmap*") and ColMap
  // ("colmap.*"): the detector is the "model.*" part.
  NamedTensors detector;
  for (auto& kv : f.tensors)
    if (kv.first.rfind("fmap", 0) != 0 && kv.first.rfind("colmap.", 0) != 0) detector.push_back(kv);
  out.model->load_state_dict(detector, mode, path);
  out.metadata = std::move(f.metadata);
  if (auto it = out.metadata.find("auxft.names"); it != out.metadata.end()) {
    try {
      out.names = parse_names_json(it->second);
    } catch (const std::exception& e) {
      throw std::runtime_error(path + ": bad auxft.names metadata: " + e.what());
    }
  }
  return out;
}

std::map<std::string, std::string> yolov8_metadata(const YoloV8& m, const std::vector<std::string>& names,
                                                   const std::string& source) {
  std::map<std::string, std::string> md = {{"auxft.model", m.arch()}, {"auxft.nc", std::to_string(m.nc())}};
  if (!names.empty()) md["auxft.names"] = nlohmann::json(names).dump();
  if (!source.empty()) md["auxft.source"] = source;
  return md;
}

}  // namespace auxft::nn
