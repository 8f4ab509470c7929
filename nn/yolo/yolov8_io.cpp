// YOLOv8 weights files (see nn/yolo/yolov8_io.h).
#include "nn/yolo/yolov8_io.h"

namespace auxft::nn {

namespace {

YoloV8Options options_of(const CheckpointMeta& meta) {
  YoloV8Options o;
  o.init = false;
  o.scale = meta.scale;
  o.nc = meta.nc;
  return o;
}

}  // namespace

YoloV8Options infer_yolov8_options(const SafetensorsFile& f, const std::string& path) {
  return options_of(CheckpointMeta::from_file(f, path));
}

LoadedYoloV8 load_yolov8(const std::string& path, LoadMode mode) {
  SafetensorsFile f = read_safetensors(path);
  LoadedYoloV8 out;
  out.metadata = f.metadata;
  const Checkpoint ckpt = Checkpoint::from_file(std::move(f), path);
  out.model = std::make_shared<YoloV8>(options_of(ckpt.meta));
  // Training checkpoints also hold the Translator ("fmap*") and ColMap
  // ("colmap.*"): the detector is the rest.
  NamedTensors detector;
  for (const auto& kv : ckpt.tensors)
    if (!ckpt::has_prefix(kv.first, ckpt::kTranslatorPrefix) && !ckpt::has_prefix(kv.first, ckpt::kColMapPrefix))
      detector.push_back(kv);
  out.model->load_state_dict(detector, mode, path);
  out.names = ckpt.meta.names;
  return out;
}

std::map<std::string, std::string> yolov8_metadata(const YoloV8& m, const std::vector<std::string>& names,
                                                   const std::string& source) {
  CheckpointMeta meta;
  meta.kind = CheckpointKind::weights;
  meta.scale = m.arch().back();
  meta.nc = m.nc();
  meta.names = names;
  meta.source = source;
  return meta.to_map();
}

}  // namespace auxft::nn
