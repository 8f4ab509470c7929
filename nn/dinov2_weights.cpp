// DINOv2 checkpoint naming: torch-hub names (the model's own) and the
// Hugging Face `Dinov2Model` names, mapped onto the hub ones. The table is in
// docs/oracle.md; it is the inverse of transformers'
// models/dinov2/convert_dinov2_to_hf.py renames.
#include <map>
#include <regex>
#include <stdexcept>

#include "core/ops/ops.h"
#include "nn/dinov2.h"
#include "nn/safetensors.h"
#include "util/parse.h"

namespace auxft::nn {

const char* dino_weight_names_str(DinoWeightNames n) {
  return n == DinoWeightNames::torch_hub ? "torch-hub" : "hugging-face";
}

namespace {

bool starts_with(const std::string& s, const std::string& p) { return s.rfind(p, 0) == 0; }

bool is_hf_key(const std::string& k) {
  return starts_with(k, "embeddings.") || starts_with(k, "encoder.layer.") || starts_with(k, "layernorm.") ||
         starts_with(k, "dinov2.");
}

// Per-block renames (suffix after "encoder.layer.{i}.").
const std::map<std::string, std::string>& block_renames() {
  static const std::map<std::string, std::string> m = {
      {"norm1.weight", "norm1.weight"},
      {"norm1.bias", "norm1.bias"},
      {"norm2.weight", "norm2.weight"},
      {"norm2.bias", "norm2.bias"},
      {"mlp.fc1.weight", "mlp.fc1.weight"},
      {"mlp.fc1.bias", "mlp.fc1.bias"},
      {"mlp.fc2.weight", "mlp.fc2.weight"},
      {"mlp.fc2.bias", "mlp.fc2.bias"},
      {"layer_scale1.lambda1", "ls1.gamma"},
      {"layer_scale2.lambda1", "ls2.gamma"},
      {"attention.output.dense.weight", "attn.proj.weight"},
      {"attention.output.dense.bias", "attn.proj.bias"},
  };
  return m;
}

const std::map<std::string, std::string>& top_renames() {
  static const std::map<std::string, std::string> m = {
      {"embeddings.cls_token", "cls_token"},
      {"embeddings.mask_token", "mask_token"},
      {"embeddings.position_embeddings", "pos_embed"},
      {"embeddings.patch_embeddings.projection.weight", "patch_embed.proj.weight"},
      {"embeddings.patch_embeddings.projection.bias", "patch_embed.proj.bias"},
      {"layernorm.weight", "norm.weight"},
      {"layernorm.bias", "norm.bias"},
  };
  return m;
}

}  // namespace

NamedTensors dinov2_to_hub_names(const NamedTensors& entries, DinoWeightNames* detected) {
  bool hf = false;
  for (const auto& [k, t] : entries) hf = hf || is_hf_key(k);
  if (detected) *detected = hf ? DinoWeightNames::hugging_face : DinoWeightNames::torch_hub;
  if (!hf) return entries;

  static const std::regex layer_re(R"(^encoder\.layer\.(\d+)\.(.+)$)");
  static const std::regex qkv_re(R"(^attention\.attention\.(query|key|value)\.(weight|bias)$)");
  NamedTensors out;
  // block index -> "weight"/"bias" -> {query, key, value}
  std::map<int, std::map<std::string, std::map<std::string, Tensor>>> qkv;
  for (const auto& [key, t] : entries) {
    std::string k = starts_with(key, "dinov2.") ? key.substr(7) : key;
    if (starts_with(k, "classifier.")) continue;  // Dinov2ForImageClassification's head
    if (auto it = top_renames().find(k); it != top_renames().end()) {
      out.emplace_back(it->second, t);
      continue;
    }
    std::smatch m;
    if (std::regex_match(k, m, layer_re)) {
      const int i = util::parse_int(m[1].str(), "DINOv2 weights: layer index of '" + key + "'");
      const std::string rest = m[2].str(), prefix = "blocks." + std::to_string(i) + ".";
      if (auto it = block_renames().find(rest); it != block_renames().end()) {
        out.emplace_back(prefix + it->second, t);
        continue;
      }
      std::smatch q;
      if (std::regex_match(rest, q, qkv_re)) {
        qkv[i][q[2].str()][q[1].str()] = t;
        continue;
      }
    }
    out.emplace_back(k, t);  // unknown: the strict load reports it as unexpected
  }
  // HF splits the packed qkv projection; hub order is rows q, then k, then v.
  for (auto& [i, kinds] : qkv) {
    for (auto& [kind, parts] : kinds) {
      const std::string name = "blocks." + std::to_string(i) + ".attn.qkv." + kind;
      for (const char* p : {"query", "key", "value"})
        if (!parts.count(p))
          throw std::runtime_error("dinov2 weights: encoder.layer." + std::to_string(i) + ".attention.attention." +
                                   p + "." + kind + " is missing (needed for " + name + ")");
      const Tensor &q = parts["query"], &k = parts["key"], &v = parts["value"];
      if (q.shape() != k.shape() || q.shape() != v.shape())
        throw std::runtime_error("dinov2 weights: query/key/value " + kind + " of layer " + std::to_string(i) +
                                 " have different shapes " + shape_str(q.shape()) + ", " + shape_str(k.shape()) +
                                 ", " + shape_str(v.shape()));
      out.emplace_back(name, concat({q, k, v}, 0));
    }
  }
  return out;
}

DinoWeightNames load_dinov2_weights(DinoV2& m, const std::string& path) {
  const SafetensorsFile f = read_safetensors(path, m.cls_token.dtype());
  DinoWeightNames names;
  const NamedTensors hub = dinov2_to_hub_names(f.tensors, &names);
  m.load_state_dict(hub, LoadMode::strict, path, false);
  return names;
}

}  // namespace auxft::nn
