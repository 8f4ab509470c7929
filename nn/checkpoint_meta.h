// The typed metadata of a model file (keys in nn/checkpoint_keys.h). Four
// kinds of file share one schema, told apart by "format" = "<kind>-<version>":
//   weights      plain YOLOv8 weights: auxft.model, auxft.nc, auxft.names,
//                auxft.source ("auxft-weights-1"; files without "format", e.g.
//                from scripts/convert_ultralytics.py or by hand, are weights
//                version 0, and so are files of a foreign format such as "pt")
//   trained      weights/last|best.safetensors of `auxft train`
//                ("auxft-checkpoint-1"): the auxft.* keys plus names, imgsz,
//                strides, translator, resample, oracle_cache, epoch
//   frozen       an `auxft export` file ("auxft-frozen-1"): arch, nc, names,
//                imgsz, strides, translator, resample, oracle[, oracle_weights_hash,
//                oracle_cache], source, source_sha256
// (training states, the fourth kind, have their own fields: nn/checkpoint.h.)
//
// from_map checks what the map alone can tell: a known format and version,
// the keys the kind requires, every value's syntax and bounds (nc <=
// kMaxClasses, imgsz a multiple of 32 <= kMaxImageSize, ...), and that the
// two spellings of a fact (nc / auxft.nc, arch / auxft.model) agree.
// from_file adds the checks against the tensors (nc vs the class bias, the
// scale vs the stem's width, translator vs fmap* tensors, names <= nc) and
// fills in what only the tensors tell. Every error is a std::runtime_error
// "<path>: metadata <key> '<value>' <why>" or "<path>: metadata has no <key> ...".
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "nn/checkpoint_keys.h"
#include "nn/safetensors.h"
#include "nn/translator.h"

namespace auxft::nn {

using MetadataMap = std::map<std::string, std::string>;

enum class CheckpointKind { weights, trained, frozen, training_state };
// "auxft-checkpoint-1" for (trained, 1); "" for (weights, 0).
std::string format_name(CheckpointKind kind, int version);
// The version this build writes (writers always write the current layout).
int current_version(CheckpointKind kind);

// The oracle a model was distilled from (trained: the cache path; frozen: its
// name and weights hash when the cache's manifest told them).
struct OracleRecord {
  std::string name;          // "oracle"
  std::string cache;         // "oracle_cache"
  std::string weights_hash;  // "oracle_weights_hash"
};

struct CheckpointMeta {
  CheckpointKind kind = CheckpointKind::weights;
  int version = ckpt::kWeightsVersion;
  char scale = 0;                  // 'n' ... 'x'; 0: not stated (from_file reads the stem)
  int64_t nc = 0;                  // 0: not stated (from_file reads the class bias)
  std::vector<std::string> names;  // at most nc, possibly none (readers name the rest class<i>)
  int64_t imgsz = 0;               // training image size; 0: not stated
  std::string translator;          // a variant or "none"; "": not stated (from_file decides by the tensors)
  ResampleRule resample = ResampleRule::reference;
  OracleRecord oracle;
  std::string source;         // auxft.source (weights, trained) or source (frozen)
  std::string source_sha256;  // frozen
  int64_t epoch = -1;         // trained: the epoch it holds; -1: not stated

  bool is_frozen() const { return kind == CheckpointKind::frozen; }
  std::string arch() const { return std::string("yolov8") + scale; }

  static CheckpointMeta from_map(const MetadataMap& m, const std::string& path);
  // from_map, then checked against (and completed from) the file's tensors.
  static CheckpointMeta from_file(const SafetensorsFile& f, const std::string& path);
  // The keys the kind writes, in its current version (the layout of the
  // writers before this type, key for key; plain weights now say "format").
  MetadataMap to_map() const;
};

// Parses auxft.names (a JSON array, or an object {"0": "person", ...}).
// Throws std::runtime_error (not a JSON array or object, an object key that
// is not a class id in [0, 999999]).
std::vector<std::string> parse_names_json(const std::string& json);

}  // namespace auxft::nn
