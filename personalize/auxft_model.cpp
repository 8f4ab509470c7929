// Loading an AuXFT checkpoint (see auxft_model.h).
#include "personalize/auxft_model.h"

#include <sstream>
#include <stdexcept>

#include "core/autograd/grad_mode.h"
#include "export/export_model.h"
#include "nn/safetensors.h"
#include "nn/yolo/yolov8_io.h"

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
  nn::SafetensorsFile f = nn::read_safetensors(path);
  AuxftModel m;
  m.path = path;
  m.metadata = f.metadata;
  if (auto it = f.metadata.find("format"); it != f.metadata.end() && it->second == "auxft-frozen-1") {
    exporting::LoadedFrozen lf = exporting::load_frozen(path);
    m.frozen = std::make_shared<exporting::FrozenModel>(std::move(lf.model));
    m.translator_variant = f.metadata.count("translator") ? f.metadata.at("translator") : "none";
    if (auto jt = f.metadata.find("imgsz"); jt != f.metadata.end()) m.imgsz = std::stoll(jt->second);
    std::istringstream in(f.metadata.count("names") ? f.metadata.at("names") : "");
    for (std::string line; std::getline(in, line);) m.names.push_back(line);
    for (auto c = static_cast<int64_t>(m.names.size()); c < m.nc(); ++c) m.names.push_back("class" + std::to_string(c));
    return m;
  }
  nn::YoloV8Options yo = nn::infer_yolov8_options(f, path);
  // Trainer checkpoints say "arch" / "nc" rather than auxft.model / auxft.nc.
  if (auto it = f.metadata.find("arch"); it != f.metadata.end() && it->second.size() == 7 &&
                                         it->second.rfind("yolov8", 0) == 0)
    yo.scale = it->second[6];
  if (auto it = f.metadata.find("nc"); it != f.metadata.end()) yo.nc = std::stoll(it->second);
  yo.init = false;
  m.yolo = std::make_shared<nn::YoloV8>(yo);

  nn::NamedTensors yolo_t, tr_t;
  for (auto& kv : f.tensors) {
    if (kv.first.rfind("model.", 0) == 0) yolo_t.push_back(kv);
    else if (kv.first.rfind("fmap", 0) == 0) tr_t.push_back(kv);
  }
  m.yolo->load_state_dict(yolo_t, nn::LoadMode::strict, path, false);

  std::string variant = "none";
  if (auto it = f.metadata.find("translator"); it != f.metadata.end()) variant = it->second;
  if (variant == "none" && !tr_t.empty()) variant = "3x3";  // a reference-style file without metadata
  if (variant != "none") {
    if (tr_t.empty()) throw std::runtime_error(path + ": translator '" + variant + "' in the metadata but no fmap* tensors");
    nn::TranslatorConfig tc;
    tc.variant = nn::parse_translator_variant(variant);
    if (auto it = f.metadata.find("resample"); it != f.metadata.end()) tc.resample = nn::parse_resample_rule(it->second);
    const auto ch = m.yolo->feature_channels();
    tc.in_channels = {ch[0], ch[1], ch[2]};
    m.translator = std::make_shared<nn::Translator>(tc);
    m.translator->load_state_dict(tr_t, nn::LoadMode::strict, path, false);
    m.translator->eval();
  }
  m.translator_variant = variant;
  m.yolo->eval();

  if (auto it = f.metadata.find("imgsz"); it != f.metadata.end()) m.imgsz = std::stoll(it->second);
  if (auto it = f.metadata.find("names"); it != f.metadata.end()) {
    std::istringstream in(it->second);  // trainer checkpoints: newline-separated
    for (std::string line; std::getline(in, line);) m.names.push_back(line);
  } else if (auto jt = f.metadata.find("auxft.names"); jt != f.metadata.end()) {
    m.names = nn::parse_names_json(jt->second);
  }
  for (auto c = static_cast<int64_t>(m.names.size()); c < m.yolo->nc(); ++c) m.names.push_back("class" + std::to_string(c));
  return m;
}

}  // namespace auxft::personalize
