// Export to the frozen safetensors file (see export_model.h).
#include "export/export_model.h"

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "export/fold_bn.h"
#include "nn/safetensors.h"
#include "nn/sha256.h"
#include "nn/yolo/yolov8_io.h"

namespace auxft::exporting {
namespace {

std::string meta_or(const Metadata& m, const std::string& k, const std::string& dflt) {
  auto it = m.find(k);
  return it == m.end() ? dflt : it->second;
}

// The oracle the model was distilled from: the name and weights hash in the
// oracle cache's manifest when the cache is still there, else the cache path.
void record_oracle(const Metadata& ckpt, Metadata& m) {
  const std::string cache = meta_or(ckpt, "oracle_cache", "");
  m["oracle"] = meta_or(ckpt, "oracle", cache.empty() ? "unknown" : cache);
  const std::filesystem::path manifest = std::filesystem::path(cache) / "manifest.json";
  if (cache.empty() || !std::filesystem::exists(manifest)) return;
  try {
    std::ifstream in(manifest);
    const nlohmann::json j = nlohmann::json::parse(in);
    const auto& o = j.at("config").at("oracle");
    m["oracle"] = o.at("name").get<std::string>();
    m["oracle_weights_hash"] = o.value("weights_hash", "");
    m["oracle_cache"] = cache;
  } catch (const std::exception&) {
    // An unreadable manifest leaves the cache path as the only record.
  }
}

}  // namespace

FoldedModel fold_checkpoint(const std::string& checkpoint) {
  nn::SafetensorsFile f = nn::read_safetensors(checkpoint);
  if (meta_or(f.metadata, "format", "") == "auxft-frozen-1") {  // already exported
    return {f.tensors, f.metadata, 0};
  }
  nn::NamedTensors keep;
  int64_t bns = 0;
  for (auto& [k, t] : f.tensors) {
    if (k.rfind("model.", 0) != 0 && k.rfind("fmap", 0) != 0) continue;  // colmap.*, anything else
    if (k.find("num_batches_tracked") != std::string::npos || k.find(".dfl.") != std::string::npos) continue;
    if (k.size() > 10 && k.compare(k.size() - 10, 10, ".bn.weight") == 0) ++bns;
    keep.emplace_back(k, t);
  }
  FoldedModel out;
  out.tensors = fold_batchnorm(keep);
  out.folded = bns;
  const nn::YoloV8Options yo = nn::infer_yolov8_options(f, checkpoint);
  Metadata& m = out.metadata;
  m["format"] = "auxft-frozen-1";
  m["arch"] = meta_or(f.metadata, "arch", std::string("yolov8") + yo.scale);
  m["nc"] = meta_or(f.metadata, "nc", std::to_string(yo.nc));
  std::string names = meta_or(f.metadata, "names", "");
  if (names.empty() && f.metadata.count("auxft.names")) {
    for (const auto& n : nn::parse_names_json(f.metadata.at("auxft.names"))) names += (names.empty() ? "" : "\n") + n;
  }
  m["names"] = names;
  m["imgsz"] = meta_or(f.metadata, "imgsz", "640");
  m["strides"] = meta_or(f.metadata, "strides", "8,16,32");
  bool has_tr = false;
  for (const auto& kv : out.tensors) has_tr = has_tr || kv.first.rfind("fmap", 0) == 0;
  m["translator"] = has_tr ? meta_or(f.metadata, "translator", "3x3") : "none";
  m["resample"] = meta_or(f.metadata, "resample", "reference");
  record_oracle(f.metadata, m);
  m["source"] = checkpoint;
  m["source_sha256"] = nn::sha256_file(checkpoint);
  return out;
}

FrozenGraph graph_from_folded(const FoldedModel& f) {
  const int64_t nc = std::stoll(f.metadata.at("nc"));
  return build_frozen_graph(f.tensors, nc, nn::parse_resample_rule(meta_or(f.metadata, "resample", "reference")));
}

ExportSummary export_safetensors(const std::string& checkpoint, const std::string& out) {
  FoldedModel f = fold_checkpoint(checkpoint);
  (void)graph_from_folded(f);  // fails here, not at load time, on a tensor the graph lacks
  nn::write_safetensors(out, f.tensors, f.metadata);
  ExportSummary s;
  s.out = out;
  s.tensors = static_cast<int64_t>(f.tensors.size());
  for (const auto& kv : f.tensors) s.parameters += kv.second.numel();
  s.folded = f.folded;
  s.metadata = f.metadata;
  return s;
}

LoadedFrozen load_frozen(const std::string& path) {
  FoldedModel f = fold_checkpoint(path);
  return {FrozenModel(graph_from_folded(f)), f.metadata};
}

}  // namespace auxft::exporting
