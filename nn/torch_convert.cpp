#include "nn/torch_convert.h"

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <regex>
#include <stdexcept>

#include "nn/checkpoint_keys.h"
#include "nn/torch_checkpoint.h"
#include "nn/torch_convert_dinov2.h"

namespace auxft::nn {
namespace {

bool has(const NamedTensors& sd, const std::string& name) {
  return std::any_of(sd.begin(), sd.end(), [&](const NamedTensor& t) { return t.first == name; });
}
const Tensor& get(const NamedTensors& sd, const std::string& name) {
  for (const auto& [k, t] : sd)
    if (k == name) return t;
  throw std::out_of_range(name);
}

char scale_from_text(const std::string& s) {
  std::smatch m;
  return std::regex_search(s, m, std::regex("yolov8([nsmlx])")) ? m[1].str()[0] : 0;
}

// convert_ultralytics.py's scale_of: the override, the model's yaml, then the file name.
char scale_of(const PyValue* model, const std::string& path, char override_scale) {
  if (override_scale) return override_scale;
  const PyValue* yaml = model ? model->attr("yaml") : nullptr;
  if (yaml && yaml->is(PyKind::dict)) {
    const PyValue* s = yaml->get("scale");
    if (s && s->is(PyKind::string) && s->text.size() == 1 && std::string("nsmlx").find(s->text) != std::string::npos)
      return s->text[0];
    const PyValue* f = yaml->get("yaml_file");
    if (f && f->is(PyKind::string) && scale_from_text(f->text)) return scale_from_text(f->text);
  }
  if (const char c = scale_from_text(std::filesystem::path(path).filename().string())) return c;
  throw std::runtime_error(path + ": cannot tell the model scale: pass --scale n|s|m|l|x");
}

// model.names: {0: 'person', ...} (sorted by key) or a list.
std::vector<std::string> names_of(const PyValue* model) {
  const PyValue* n = model ? model->attr("names") : nullptr;
  std::vector<std::string> out;
  if (!n) return out;
  if (n->is(PyKind::list) || n->is(PyKind::tuple)) {
    for (const PyValue* v : n->items)
      if (v->is(PyKind::string)) out.push_back(v->text);
  } else if (n->is(PyKind::dict)) {
    std::vector<std::pair<int64_t, std::string>> kv;
    for (const auto& [k, v] : n->entries)
      if (k->is(PyKind::integer) && v->is(PyKind::string)) kv.emplace_back(k->integer, v->text);
    std::sort(kv.begin(), kv.end());
    for (auto& [k, v] : kv) out.push_back(v);
  }
  return out;
}

// str(ckpt.get("version", "")) for the strings, ints and None ultralytics writes.
std::string version_of(const PyValue& root) {
  const PyValue* v = root.is(PyKind::dict) ? root.get("version") : nullptr;
  if (!v) return "";
  if (v->is(PyKind::string)) return v->text;
  if (v->is(PyKind::integer)) return std::to_string(v->integer);
  if (v->is(PyKind::none)) return "None";
  return "";
}

std::string replace_double_spaces(std::string s) {  // Python's str.replace("  ", " "): one left-to-right pass
  std::string out;
  for (size_t i = 0; i < s.size(); ++i) {
    if (s[i] == ' ' && i + 1 < s.size() && s[i + 1] == ' ') ++i;
    out += s[i];
  }
  return out;
}

ConvertedCheckpoint convert_yolo(const TorchCheckpoint& ck, char scale_override) {
  const std::string& path = ck.path();
  const PyValue& root = ck.root();
  const PyValue* model = nullptr;
  NamedTensors sd;
  if (TorchCheckpoint::is_tensor_dict(root)) {
    sd = ck.state_dict(root, "the state dict");
  } else {
    const PyValue* m = &root;
    if (root.is(PyKind::dict)) {  // prefer the EMA weights, as ultralytics' loader does
      const PyValue* ema = root.get("ema");
      m = ema && !ema->is(PyKind::none) ? ema : root.get("model");
      if (!m || m->is(PyKind::none)) throw std::runtime_error(path + ": no 'ema' or 'model' entry");
    }
    model = TorchCheckpoint::is_module(*m) ? m : nullptr;
    sd = ck.state_dict(*m, "the model");
  }
  if (!has(sd, ckpt::kStemWeightName) || !has(sd, "model.22.dfl.conv.weight"))
    throw std::runtime_error(path + ": not a YOLOv8 detection state dict (no model.0.conv.weight / model.22.dfl)");
  for (const auto& [k, t] : sd)
    if (ckpt::has_prefix(k, "model.22.cv4") || ckpt::has_prefix(k, "model.22.proto"))
      throw std::runtime_error(path + ": a segmentation/pose head; only detection models are supported");
  if (!has(sd, ckpt::kClassBiasName) || get(sd, ckpt::kClassBiasName).dim() != 1)
    throw std::runtime_error(path + ": no 1-d " + std::string(ckpt::kClassBiasName));
  const int64_t nc = get(sd, ckpt::kClassBiasName).size(0);
  const char scale = scale_of(model, path, scale_override);
  ConvertedCheckpoint out;
  out.kind = TorchModelKind::yolo;
  out.metadata[ckpt::kAuxftModel] = std::string("yolov8") + scale;
  out.metadata[ckpt::kAuxftNc] = std::to_string(nc);
  out.metadata[ckpt::kFormat] = "pt";
  const std::vector<std::string> names = names_of(model);
  if (!names.empty()) out.metadata[ckpt::kAuxftNames] = python_json_list(names);
  out.metadata[ckpt::kAuxftSource] = replace_double_spaces(
      "ultralytics " + version_of(root) + " " + std::filesystem::path(path).filename().string());
  int64_t params = 0;
  for (const auto& [k, t] : sd)
    if (k.find("num_batches") == std::string::npos && k.find("running") == std::string::npos) params += t.numel();
  out.summary = "yolov8" + std::string(1, scale) + ", nc=" + std::to_string(nc) + ", " + std::to_string(sd.size()) +
                " tensors, " + std::to_string(params) + " parameters" + (model ? "" : " (a plain state dict)");
  out.tensors = std::move(sd);
  return out;
}

}  // namespace

std::string python_json_list(const std::vector<std::string>& items) {
  std::string out = "[";
  char buf[16];
  for (size_t n = 0; n < items.size(); ++n) {
    if (n) out += ", ";
    out += '"';
    const std::string& s = items[n];
    for (size_t i = 0; i < s.size();) {
      const auto c = static_cast<unsigned char>(s[i]);
      uint32_t cp = c;
      size_t len = 1;
      if (c >= 0xf0) len = 4, cp = c & 0x07u;
      else if (c >= 0xe0) len = 3, cp = c & 0x0fu;
      else if (c >= 0xc0) len = 2, cp = c & 0x1fu;
      if (i + len > s.size()) len = 1, cp = c;  // a broken sequence: written as its byte
      for (size_t j = 1; j < len; ++j) cp = (cp << 6) | (static_cast<unsigned char>(s[i + j]) & 0x3fu);
      i += len;
      if (cp == '"') out += "\\\"";
      else if (cp == '\\') out += "\\\\";
      else if (cp == '\n') out += "\\n";
      else if (cp == '\r') out += "\\r";
      else if (cp == '\t') out += "\\t";
      else if (cp == '\b') out += "\\b";
      else if (cp == '\f') out += "\\f";
      else if (cp < 0x20 || cp > 0x7f) {
        if (cp > 0xffff) {  // a UTF-16 surrogate pair, as json.dumps writes it
          cp -= 0x10000;
          std::snprintf(buf, sizeof buf, "\\u%04x\\u%04x", 0xd800 + (cp >> 10), 0xdc00 + (cp & 0x3ffu));
        } else {
          std::snprintf(buf, sizeof buf, "\\u%04x", cp);
        }
        out += buf;
      } else {
        out += static_cast<char>(cp);
      }
    }
    out += '"';
  }
  return out + "]";
}

ConvertedCheckpoint convert_torch_checkpoint(const std::string& path, TorchModelKind kind, char scale) {
  const TorchCheckpoint ck(path);
  if (kind == TorchModelKind::automatic) kind = looks_like_dinov2(ck) ? TorchModelKind::dinov2 : TorchModelKind::yolo;
  return kind == TorchModelKind::dinov2 ? convert_dinov2(ck) : convert_yolo(ck, scale);
}

}  // namespace auxft::nn
