// Loading an AuXFT checkpoint (see auxft_model.h).
#include "personalize/auxft_model.h"

#include <stdexcept>

#include "core/autograd/grad_mode.h"
#include "export/checkpoint_model.h"
#include "export/export_model.h"
#include "nn/safetensors.h"

namespace auxft::personalize {

int64_t AuxftModel::num_parameters(bool with_translator) const {
  if (frozen) {
    int64_t n = 0;
    for (const auto& node : frozen->graph().nodes) {
      const bool tr = node.name.rfind("fmap", 0) == 0;
      if (tr && !with_translator) continue;
      n += (node.weight.defined() ? node.weight.numel() : 0) + (node.bias.defined() ? node.bias.numel() : 0);
    }
    return n;
  }
  int64_t n = yolo->num_parameters();
  if (with_translator && translator) n += translator->num_parameters();
  return n;
}

int64_t AuxftModel::nc() const { return frozen ? frozen->graph().nc : yolo->nc(); }

std::array<int64_t, 3> AuxftModel::feature_channels() const {
  if (!frozen) {
    const auto c = yolo->feature_channels();
    return {c[0], c[1], c[2]};
  }
  // The channels of P3-P5 are the input widths of the first Detect convs.
  std::array<int64_t, 3> c{};
  for (const auto& node : frozen->graph().nodes)
    for (int l = 0; l < 3; ++l)
      if (node.name == "model.22.cv2." + std::to_string(l) + ".0") c[l] = node.weight.size(1);
  return c;
}

bool AuxftModel::has_translator() const { return frozen ? frozen->graph().r1 >= 0 : translator != nullptr; }

int64_t AuxftModel::r1_channels() const {
  if (!has_translator()) return 0;
  if (!frozen) return translator->config().oracle_dim;
  for (const auto& node : frozen->graph().nodes)
    if (node.name == "fmap1" || node.name == "fmap21") return node.weight.size(0);
  return 0;
}

ModelPass AuxftModel::forward(const Tensor& x, bool with_r1) {
  NoGradGuard ng;
  ModelPass p;
  if (frozen) {
    exporting::FrozenOutput o = frozen->run(x, with_r1);
    p.y = o.y;
    p.feats = o.feats;
    p.r1 = o.r1;
    return p;
  }
  nn::YoloV8Output o = yolo->forward(x);
  p.y = o.y;
  p.feats = o.feats;
  if (with_r1 && translator) p.r1 = translator->forward(o.feats, grid(x.size(2)))[0];
  return p;
}

AuxftModel load_auxft_model(const std::string& path) {
  const nn::SafetensorsFile f = nn::read_safetensors(path);
  // Metadata checked against bounds and the tensors before anything is sized from it.
  const exporting::CheckpointInfo info = exporting::checkpoint_info(f, path);
  AuxftModel m;
  m.path = path;
  m.metadata = f.metadata;
  m.names = info.names;
  if (info.imgsz > 0) m.imgsz = info.imgsz;
  m.translator_variant = info.translator;
  if (info.frozen) {
    exporting::LoadedFrozen lf = exporting::load_frozen(path);
    m.frozen = std::make_shared<exporting::FrozenModel>(std::move(lf.model));
  } else {
    exporting::CheckpointModel cm = exporting::load_checkpoint_model(f, path);  // strict
    m.yolo = std::move(cm.yolo);
    m.translator = std::move(cm.translator);
  }
  for (auto c = static_cast<int64_t>(m.names.size()); c < m.nc(); ++c) m.names.push_back("class" + std::to_string(c));
  return m;
}

}  // namespace auxft::personalize
