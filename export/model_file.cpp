// Telling model files apart by content (see model_file.h).
#include "export/model_file.h"

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "export/onnx_reader.h"
#include "nn/checkpoint_keys.h"

namespace auxft::exporting {
namespace {

namespace fs = std::filesystem;

// The safetensors JSON header, or "" when the file does not start like one.
std::string safetensors_header(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  unsigned char len_bytes[8];
  if (!in.read(reinterpret_cast<char*>(len_bytes), 8)) return "";
  uint64_t n = 0;
  for (int i = 7; i >= 0; --i) n = (n << 8) | len_bytes[i];
  std::error_code ec;
  const auto size = fs::file_size(path, ec);
  if (ec || n < 2 || n > size - 8 || n > (uint64_t{100} << 20)) return "";
  std::string header(n, '\0');
  if (!in.read(header.data(), static_cast<std::streamsize>(n)) || header[0] != '{') return "";
  return header;
}

bool starts_with(const std::string& s, const std::string& prefix) { return s.rfind(prefix, 0) == 0; }

}  // namespace

ModelFileType sniff_model_file(const std::string& path) {
  if (!safetensors_header(path).empty()) return ModelFileType::safetensors;
  std::ifstream in(path, std::ios::binary);
  char magic[4] = {};
  in.read(magic, 4);
  if (in && std::string(magic, 4) == std::string("PK\3\4", 4)) return ModelFileType::torch_zip;
  if (is_onnx_file(path)) return ModelFileType::onnx;
  return ModelFileType::unknown;
}

std::string safetensors_format(const std::string& path) {
  const nlohmann::json j = nlohmann::json::parse(safetensors_header(path), nullptr, false);
  if (!j.is_object()) return "";
  const auto meta = j.find("__metadata__");
  if (meta == j.end() || !meta->is_object()) return "";
  const auto f = meta->find(nn::ckpt::kFormat);
  return f != meta->end() && f->is_string() ? f->get<std::string>() : "";
}

std::string describe_model_file(const std::string& path) {
  switch (sniff_model_file(path)) {
    case ModelFileType::onnx: return "an ONNX model";
    case ModelFileType::torch_zip: return "a PyTorch zip (.pt/.pth)";
    case ModelFileType::unknown: return "not a model file (neither safetensors nor ONNX)";
    case ModelFileType::safetensors: break;
  }
  const std::string format = safetensors_format(path);
  auto is = [&](const char* name) { return starts_with(format, std::string(name) + "-"); };
  if (!starts_with(format, nn::ckpt::kFormatNamespace) || is(nn::ckpt::kWeightsFormat)) return "plain YOLOv8 weights";
  if (is(nn::ckpt::kCheckpointFormat)) return "a training checkpoint";
  if (is(nn::ckpt::kFrozenFormat)) return "an exported model (" + format + ")";
  if (is(nn::ckpt::kTrainingStateFormat)) return "a training state (resume reads it)";
  return "a safetensors file of format '" + format + "'";
}

}  // namespace auxft::exporting
