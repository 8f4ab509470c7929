#include "nn/torch_convert_dinov2.h"

#include <filesystem>
#include <map>
#include <set>
#include <stdexcept>

namespace auxft::nn {
namespace {

constexpr int64_t D = 384, kDepth = 12, kHidden = 1536, kPatch = 14, kPositions = 1370;
constexpr int64_t kVitS14Parameters = 22056576;

using Shapes = std::map<std::string, Shape>;

Shapes hub_shapes() {
  Shapes s{{"cls_token", {1, 1, D}},       {"pos_embed", {1, kPositions, D}}, {"mask_token", {1, D}},
           {"patch_embed.proj.weight", {D, 3, kPatch, kPatch}}, {"patch_embed.proj.bias", {D}},
           {"norm.weight", {D}},           {"norm.bias", {D}}};
  for (int64_t i = 0; i < kDepth; ++i) {
    const std::string p = "blocks." + std::to_string(i) + ".";
    for (const char* n : {"norm1.weight", "norm1.bias", "attn.proj.bias", "ls1.gamma", "norm2.weight", "norm2.bias",
                          "mlp.fc2.bias", "ls2.gamma"})
      s[p + n] = {D};
    s[p + "attn.qkv.weight"] = {3 * D, D};
    s[p + "attn.qkv.bias"] = {3 * D};
    s[p + "attn.proj.weight"] = {D, D};
    s[p + "mlp.fc1.weight"] = {kHidden, D};
    s[p + "mlp.fc1.bias"] = {kHidden};
    s[p + "mlp.fc2.weight"] = {D, kHidden};
  }
  return s;
}

Shapes hf_shapes() {
  Shapes s{{"embeddings.cls_token", {1, 1, D}}, {"embeddings.mask_token", {1, D}},
           {"embeddings.position_embeddings", {1, kPositions, D}},
           {"embeddings.patch_embeddings.projection.weight", {D, 3, kPatch, kPatch}},
           {"embeddings.patch_embeddings.projection.bias", {D}}, {"layernorm.weight", {D}}, {"layernorm.bias", {D}}};
  for (int64_t i = 0; i < kDepth; ++i) {
    const std::string p = "encoder.layer." + std::to_string(i) + ".";
    for (const char* n : {"norm1.weight", "norm1.bias", "norm2.weight", "norm2.bias", "attention.output.dense.bias",
                          "layer_scale1.lambda1", "layer_scale2.lambda1", "mlp.fc2.bias"})
      s[p + n] = {D};
    for (const char* n : {"query", "key", "value"}) {
      s[p + "attention.attention." + n + ".weight"] = {D, D};
      s[p + "attention.attention." + n + ".bias"] = {D};
    }
    s[p + "attention.output.dense.weight"] = {D, D};
    s[p + "mlp.fc1.weight"] = {kHidden, D};
    s[p + "mlp.fc1.bias"] = {kHidden};
    s[p + "mlp.fc2.weight"] = {D, kHidden};
  }
  return s;
}

bool starts_with(const std::string& s, const std::string& p) { return s.rfind(p, 0) == 0; }

// convert_dinov2.py's load_state_dict: unwrap, keep tensors, strip prefixes.
const PyValue& unwrap(const PyValue& root) {
  const PyValue* v = &root;
  for (const char* key : {"model", "state_dict", "teacher"})
    if (v->is(PyKind::dict) && v->get(key) && v->get(key)->is(PyKind::dict)) v = v->get(key);
  return *v;
}

NamedTensors strip_prefixes(NamedTensors sd) {
  bool hf_wrapped = false;
  for (const auto& [k, t] : sd) hf_wrapped |= starts_with(k, "dinov2.");
  if (hf_wrapped) {
    NamedTensors kept;
    for (auto& [k, t] : sd)
      if (starts_with(k, "dinov2.")) kept.emplace_back(k.substr(7), std::move(t));
    sd = std::move(kept);
  }
  for (const std::string prefix : {"module.", "backbone."}) {
    bool all = !sd.empty();
    for (const auto& [k, t] : sd) all &= starts_with(k, prefix);
    if (all)
      for (auto& [k, t] : sd) k = k.substr(prefix.size());
  }
  return sd;
}

std::string shape_str(const Shape& s) {
  std::string o = "(";
  for (size_t i = 0; i < s.size(); ++i) o += (i ? ", " : "") + std::to_string(s[i]);
  return o + (s.size() == 1 ? ",)" : ")");
}

}  // namespace

bool looks_like_dinov2(const TorchCheckpoint& ck) {
  const PyValue& v = unwrap(ck.root());
  if (!v.is(PyKind::dict)) return false;
  for (const auto& [k, t] : v.entries)
    if (k->is(PyKind::string) && t->is(PyKind::tensor))
      for (const char* marker : {"cls_token", "embeddings.cls_token", "dinov2.embeddings.cls_token",
                                 "module.cls_token", "backbone.cls_token"})
        if (k->text == marker) return true;
  return false;
}

ConvertedCheckpoint convert_dinov2(const TorchCheckpoint& ck) {
  const std::string& path = ck.path();
  const PyValue& v = unwrap(ck.root());
  if (!v.is(PyKind::dict)) throw std::runtime_error(path + ": expected a state dict, got a " + v.describe());
  NamedTensors sd = strip_prefixes(ck.state_dict(v, "the state dict"));
  bool hf = false;
  for (const auto& [k, t] : sd) hf |= starts_with(k, "embeddings.");
  const std::string naming = hf ? "hugging-face" : "torch-hub";
  const Shapes want = hf ? hf_shapes() : hub_shapes();
  std::map<std::string, const Tensor*> have;
  for (const auto& [k, t] : sd) have[k] = &t;
  std::string problems;
  for (const auto& [k, shape] : want) {
    const auto it = have.find(k);
    if (it == have.end()) problems += "\n  missing " + k + " " + shape_str(shape);
    else if (it->second->shape() != shape)
      problems += "\n  " + k + ": shape " + shape_str(it->second->shape()) + ", expected " + shape_str(shape);
  }
  for (const auto& [k, t] : have)
    if (!want.count(k)) problems += "\n  unexpected " + k + " " + shape_str(t->shape());
  if (!problems.empty())
    throw std::runtime_error(path + ": not a DINOv2 ViT-S/14 state dict (" + naming + " names):" + problems);
  int64_t n = 0;
  for (const auto& [k, t] : sd) n += t.numel();
  if (n != kVitS14Parameters)
    throw std::runtime_error(path + ": " + std::to_string(n) + " parameters, expected " + std::to_string(kVitS14Parameters));
  ConvertedCheckpoint out;
  out.kind = TorchModelKind::dinov2;
  out.metadata = {{"format", "pt"}, {"names", naming}, {"source", std::filesystem::path(path).filename().string()},
                  {"model", "dinov2_vits14"}};
  out.summary = "dinov2_vits14, " + std::to_string(sd.size()) + " tensors, " + std::to_string(n) + " parameters, " +
                naming + " names";
  out.tensors = std::move(sd);
  return out;
}

}  // namespace auxft::nn
