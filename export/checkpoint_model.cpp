// Loading a checked checkpoint into its model (see checkpoint_model.h).
#include "export/checkpoint_model.h"

#include <algorithm>
#include <sstream>
#include <stdexcept>

#include "export/fold_bn.h"

namespace auxft::exporting {
namespace {

nn::TranslatorConfig translator_config(const nn::CheckpointMeta& meta, const nn::YoloV8& yolo) {
  nn::TranslatorConfig tc;
  tc.variant = nn::parse_translator_variant(meta.translator);
  tc.resample = meta.resample;
  const auto ch = yolo.feature_channels();
  tc.in_channels = {ch[0], ch[1], ch[2]};
  return tc;
}

std::shared_ptr<nn::YoloV8> empty_yolo(const nn::CheckpointMeta& meta) {
  nn::YoloV8Options yo;
  yo.scale = meta.scale;
  yo.nc = meta.nc;
  yo.init = false;
  return std::make_shared<nn::YoloV8>(yo);
}

}  // namespace

CheckpointInfo checkpoint_info(const nn::CheckpointMeta& meta) {
  CheckpointInfo info;
  info.scale = meta.scale;
  info.nc = meta.nc;
  info.names = meta.names;
  info.imgsz = meta.imgsz;
  info.translator = meta.translator;
  info.resample = meta.resample;
  info.frozen = meta.is_frozen();
  return info;
}

CheckpointInfo checkpoint_info(const nn::SafetensorsFile& f, const std::string& path) {
  return checkpoint_info(nn::CheckpointMeta::from_file(f, path));
}

CheckpointModel load_checkpoint_model(const nn::Checkpoint& ckpt, const std::string& path) {
  CheckpointModel m;
  m.meta = ckpt.meta;
  if (m.meta.is_frozen()) throw std::runtime_error(path + ": an exported (frozen) file, not a training checkpoint");
  m.yolo = empty_yolo(m.meta);
  m.yolo->load_state_dict(ckpt.detector_tensors(), nn::LoadMode::strict, path, false);
  m.yolo->eval();
  if (m.meta.translator != "none") {
    m.translator = std::make_shared<nn::Translator>(translator_config(m.meta, *m.yolo));
    m.translator->load_state_dict(ckpt.translator_tensors(), nn::LoadMode::strict, path, false);
    m.translator->eval();
  }
  return m;
}

CheckpointModel load_checkpoint_model(const nn::SafetensorsFile& f, const std::string& path) {
  return load_checkpoint_model(nn::Checkpoint::from_file(f, path), path);
}

std::map<std::string, Shape> expected_frozen_shapes(const nn::CheckpointMeta& meta) {
  const auto yolo = empty_yolo(meta);
  nn::NamedTensors state = yolo->state_dict();
  if (meta.translator != "none")
    for (auto& kv : nn::Translator(translator_config(meta, *yolo)).state_dict()) state.push_back(kv);
  nn::NamedTensors kept;
  for (auto& kv : state)
    if (kv.first.find("num_batches_tracked") == std::string::npos && kv.first.find(".dfl.") == std::string::npos)
      kept.push_back(kv);
  return folded_shapes(kept);
}

void check_frozen_tensors(const nn::Checkpoint& ckpt, const std::string& path) {
  const nn::CheckpointMeta& meta = ckpt.meta;
  std::map<std::string, Shape> want = expected_frozen_shapes(meta);
  std::vector<std::string> problems;
  for (const auto& [name, t] : ckpt.tensors) {
    auto it = want.find(name);
    if (it == want.end()) {
      problems.push_back("unexpected: " + name);
      continue;
    }
    if (t.shape() != it->second)
      problems.push_back("shape mismatch: " + name + " expected " + shape_str(it->second) + " found " + shape_str(t.shape()));
    want.erase(it);
  }
  for (const auto& kv : want) problems.push_back("missing: " + kv.first);
  if (problems.empty()) return;
  // The first 3 (every one with --verbose: nn::verbose_load_errors).
  std::ostringstream os;
  const size_t shown = nn::verbose_load_errors() ? problems.size() : std::min<size_t>(problems.size(), 3);
  for (size_t i = 0; i < shown; ++i) os << "\n  " << problems[i];
  if (shown < problems.size()) os << "\n  ... and " << problems.size() - shown << " more (--verbose lists all)";
  throw std::runtime_error(path + ": not an export of yolov8" + std::string(1, meta.scale) + " (nc " +
                           std::to_string(meta.nc) + ", translator " + meta.translator + "): " +
                           std::to_string(problems.size()) + " problem(s)" + os.str());
}

}  // namespace auxft::exporting
