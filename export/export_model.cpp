// Export to the frozen safetensors file (see export_model.h).
#include "export/export_model.h"

#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "export/checkpoint_model.h"
#include "export/fold_bn.h"
#include "nn/checkpoint.h"
#include "nn/safetensors.h"
#include "util/sha256.h"

namespace auxft::exporting {
namespace {

namespace fs = std::filesystem;

// The oracle the model was distilled from: the name and weights hash in the
// oracle cache's manifest when the cache is still there, else the cache path.
nn::OracleRecord exported_oracle(const nn::OracleRecord& trained) {
  const std::string& cache = trained.cache;
  nn::OracleRecord o;
  o.name = !trained.name.empty() ? trained.name : cache.empty() ? "unknown" : cache;
  const fs::path manifest = fs::path(cache) / "manifest.json";
  if (cache.empty() || !fs::exists(manifest)) return o;
  try {
    std::ifstream in(manifest);
    const nlohmann::json j = nlohmann::json::parse(in);
    const auto& oracle = j.at("config").at("oracle");
    o.name = oracle.at("name").get<std::string>();
    o.weights_hash = oracle.value("weights_hash", "");
    o.cache = cache;  // (to_map writes the cache and the hash together)
  } catch (const std::exception&) {
    // An unreadable manifest leaves the cache path as the only record.
  }
  return o;
}

// The metadata of the export of a loaded checkpoint.
nn::CheckpointMeta exported_meta(const CheckpointModel& cm, const std::string& checkpoint) {
  nn::CheckpointMeta m = cm.meta;
  m.kind = nn::CheckpointKind::frozen;
  m.version = nn::current_version(m.kind);
  if (m.imgsz <= 0) m.imgsz = 640;
  if (!cm.translator) m.translator = "none";
  m.oracle = exported_oracle(cm.meta.oracle);
  m.source = checkpoint;
  m.source_sha256 = util::sha256_file(checkpoint);
  m.epoch = -1;
  return m;
}

// What gets exported of the loaded model: its own tensors (so every shape is
// the model's), without num_batches_tracked and the constant DFL weights.
nn::NamedTensors exportable_tensors(const CheckpointModel& cm) {
  nn::NamedTensors state = cm.yolo->state_dict();
  if (cm.translator)
    for (auto& kv : cm.translator->state_dict()) state.push_back(kv);
  nn::NamedTensors keep;
  for (auto& kv : state)
    if (kv.first.find("num_batches_tracked") == std::string::npos && kv.first.find(".dfl.") == std::string::npos)
      keep.push_back(kv);
  return keep;
}

int64_t count_batchnorms(const nn::NamedTensors& state) {
  int64_t n = 0;
  for (const auto& kv : state) {
    const std::string& k = kv.first;
    if (k.size() > 10 && k.compare(k.size() - 10, 10, ".bn.weight") == 0) ++n;
  }
  return n;
}

// True when `path` starts like a safetensors file whose metadata does not
// mark it as an export: a training checkpoint, a weights file, a training
// state. Only the header is read.
bool is_unexported_safetensors(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  unsigned char len_bytes[8];
  if (!in.read(reinterpret_cast<char*>(len_bytes), 8)) return false;
  uint64_t n = 0;
  for (int i = 7; i >= 0; --i) n = (n << 8) | len_bytes[i];
  std::error_code ec;
  const auto size = fs::file_size(path, ec);
  if (ec || n < 2 || n > size - 8 || n > (uint64_t{100} << 20)) return false;
  std::string header(n, '\0');
  if (!in.read(header.data(), static_cast<std::streamsize>(n))) return false;
  const nlohmann::json j = nlohmann::json::parse(header, nullptr, false);
  if (!j.is_object()) return false;
  const auto meta = j.find("__metadata__");
  const std::string frozen = std::string(nn::ckpt::kFrozenFormat) + "-";
  const bool exported = meta != j.end() && meta->is_object() && meta->value(nn::ckpt::kFormat, "").rfind(frozen, 0) == 0;
  return !exported;
}

}  // namespace

void check_export_destination(const std::string& weights, const std::string& out, bool force) {
  std::error_code ec;
  if (!fs::exists(out, ec)) return;
  // Any spelling of the same file, hard links included (same device and inode).
  if (fs::equivalent(weights, out, ec))
    throw std::runtime_error("--out " + out + " is the same file as --weights " + weights +
                             ": refusing to replace the checkpoint being exported");
  if (!force && is_unexported_safetensors(out))
    throw std::runtime_error("--out " + out +
                             " exists and is a training checkpoint or weights file (no auxft-frozen-1 format): refusing "
                             "to overwrite it (pass --force to replace it)");
}

FoldedModel fold_checkpoint(const std::string& checkpoint) {
  nn::SafetensorsFile f = nn::read_safetensors(checkpoint);
  nn::MetadataMap metadata = f.metadata;
  const nn::Checkpoint ckpt = nn::Checkpoint::from_file(std::move(f), checkpoint);
  if (ckpt.meta.is_frozen()) {  // already exported
    check_frozen_tensors(ckpt, checkpoint);
    return {ckpt.tensors, std::move(metadata), 0};
  }
  const CheckpointModel cm = load_checkpoint_model(ckpt, checkpoint);
  const nn::NamedTensors keep = exportable_tensors(cm);
  FoldedModel out;
  out.tensors = fold_batchnorm(keep);
  out.folded = count_batchnorms(keep);
  out.metadata = exported_meta(cm, checkpoint).to_map();
  return out;
}

FrozenGraph graph_from_folded(const FoldedModel& f) {
  const nn::CheckpointMeta meta = nn::CheckpointMeta::from_map(f.metadata, "export: folded metadata");
  if (meta.nc == 0) throw std::runtime_error(std::string("export: folded metadata: no '") + nn::ckpt::kNc + "'");
  return build_frozen_graph(f.tensors, meta.nc, meta.resample);
}

ExportSummary export_safetensors(const std::string& checkpoint, const std::string& out, bool force) {
  check_export_destination(checkpoint, out, force);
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
