// Loading a detector (see detector.h).
#include "export/detector.h"

#include "export/checkpoint_model.h"
#include "export/detector_eager.h"
#include "export/detector_frozen.h"
#include "export/export_model.h"
#include "nn/safetensors.h"

namespace auxft::exporting {

void fill_class_names(std::vector<std::string>& names, int64_t nc) {
  for (auto c = static_cast<int64_t>(names.size()); c < nc; ++c) names.push_back("class" + std::to_string(c));
}

std::unique_ptr<Detector> load_detector(const std::string& path) {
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
  if (info.frozen) return std::make_unique<FrozenDetector>(std::move(load_frozen(path).model), std::move(file));
  CheckpointModel cm = load_checkpoint_model(f, path);  // strict
  return std::make_unique<EagerDetector>(std::move(cm.yolo), std::move(cm.translator), std::move(file));
}

}  // namespace auxft::exporting
