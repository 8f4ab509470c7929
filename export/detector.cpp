// Loading a detector (see detector.h).
#include "export/detector.h"

#include <stdexcept>

#include "export/checkpoint_model.h"
#include "export/detector_eager.h"
#include "export/detector_frozen.h"
#include "export/detector_onnx.h"
#include "export/export_model.h"
#include "export/model_file.h"
#include "nn/safetensors.h"

namespace auxft::exporting {
namespace {

std::unique_ptr<Detector> load_safetensors_detector(const std::string& path) {
  const nn::SafetensorsFile f = nn::read_safetensors(path);
  // Metadata checked against bounds and the tensors before anything is sized from it.
  const CheckpointInfo info = checkpoint_info(f, path);
  DetectorInfo file;
  file.path = path;
  file.arch = std::string("yolov8") + info.scale;
  file.names = info.names;
  if (info.imgsz > 0) file.imgsz = info.imgsz;
  file.translator_variant = info.translator;
  file.metadata = f.metadata;
  file.file_kind = describe_model_file(path);
  if (info.frozen) return std::make_unique<FrozenDetector>(std::move(load_frozen(path).model), std::move(file));
  CheckpointModel cm = load_checkpoint_model(f, path);  // strict
  return std::make_unique<EagerDetector>(std::move(cm.yolo), std::move(cm.translator), std::move(file));
}

}  // namespace

void fill_class_names(std::vector<std::string>& names, int64_t nc) {
  for (auto c = static_cast<int64_t>(names.size()); c < nc; ++c) names.push_back("class" + std::to_string(c));
}

void Detector::require_features(const std::string& purpose) const {
  if (has_features()) return;
  throw std::invalid_argument(path() + ": " + info_.file_kind + " without the p3, p4, p5 outputs that " + purpose +
                              " needs (export it again with this auxft, or use the .safetensors model)");
}

void Detector::require_translator(const std::string& purpose) const {
  if (has_translator()) return;
  const std::string kind = info_.file_kind == "plain YOLOv8 weights" ? "plain YOLOv8 weights lack"
                                                                      : info_.file_kind + " without";
  throw std::invalid_argument(path() + ": " + kind + " the Translator (R1) needed by " + purpose +
                              " (use a model trained with distillation)");
}

std::unique_ptr<Detector> load_detector(const std::string& path) {
  switch (sniff_model_file(path)) {
    case ModelFileType::onnx: return OnnxDetector::load(path);
    case ModelFileType::safetensors: return load_safetensors_detector(path);
    case ModelFileType::torch_zip:
      throw std::runtime_error(path + ": a PyTorch zip (.pt/.pth), but a model file here is .safetensors or .onnx: "
                               "convert it first (auxft convert " + path + " -o model.safetensors)");
    case ModelFileType::unknown: break;
  }
  throw std::runtime_error(path + ": not a model file (neither safetensors nor ONNX); expected a training checkpoint, "
                           "an `auxft export` file or an .onnx");
}

}  // namespace auxft::exporting
