// The spelling of every checkpoint file (nn/checkpoint.h): tensor-name
// prefixes, metadata keys, format names and the bounds on what metadata may
// ask for. Written here once; every reader and writer uses these names.
#pragma once

#include <cstdint>
#include <cstring>
#include <string>

namespace auxft::nn::ckpt {

// --- Tensor names of a model file (weights, training checkpoint, export) ---
inline constexpr const char* kDetectorPrefix = "model.";    // YOLOv8 ("model.<i>.*", ultralytics' names)
inline constexpr const char* kClassBranchPrefix = "model.22.cv3";  // Detect's class branch (width nc)
inline constexpr const char* kClassBiasName = "model.22.cv3.0.2.bias";  // [nc]: tells the class count
inline constexpr const char* kStemWeightName = "model.0.conv.weight";   // [w, 3, 3, 3]: tells the scale
inline constexpr const char* kTranslatorPrefix = "fmap";    // Translator (the reference's names)
inline constexpr const char* kColMapPrefix = "colmap.";     // ColMap (visualisation only)

// --- Tensor names of a training state (weights/last_state.safetensors) ---
inline constexpr const char* kStateModelPrefix = "model/";  // + the model-file name
inline constexpr const char* kStateOptimPrefix = "optim/";  // + "<group>.<i>.<slot>" or "steps"
inline constexpr const char* kStateEmaPrefix = "ema/";      // + the model-file name

inline bool has_prefix(const std::string& name, const char* prefix) { return name.rfind(prefix, 0) == 0; }
inline std::string strip_prefix(const std::string& name, const char* prefix) { return name.substr(std::strlen(prefix)); }

// --- Metadata keys ---
inline constexpr const char* kFormat = "format";  // "<kind>-<version>", e.g. "auxft-checkpoint-1"
// Written by every model file of ours (and scripts/convert_ultralytics.py):
inline constexpr const char* kAuxftModel = "auxft.model";  // "yolov8n" ... "yolov8x"
inline constexpr const char* kAuxftNc = "auxft.nc";        // class count, decimal
inline constexpr const char* kAuxftNames = "auxft.names";  // JSON array (or {"<id>": name})
inline constexpr const char* kAuxftSource = "auxft.source";  // free text
// Training checkpoints and exports:
inline constexpr const char* kArch = "arch";  // as auxft.model (exports)
inline constexpr const char* kNc = "nc";      // as auxft.nc (exports)
inline constexpr const char* kNames = "names";  // newline-separated
inline constexpr const char* kImgsz = "imgsz";
inline constexpr const char* kStrides = "strides";  // always "8,16,32"
inline constexpr const char* kTranslator = "translator";  // a variant or "none"
inline constexpr const char* kResample = "resample";
inline constexpr const char* kOracle = "oracle";
inline constexpr const char* kOracleCache = "oracle_cache";
inline constexpr const char* kOracleWeightsHash = "oracle_weights_hash";
inline constexpr const char* kSource = "source";  // exports: the checkpoint's path
inline constexpr const char* kSourceSha256 = "source_sha256";
inline constexpr const char* kEpoch = "epoch";
// Training states:
inline constexpr const char* kStep = "step";
inline constexpr const char* kBestFitness = "best_fitness";
inline constexpr const char* kBestEpoch = "best_epoch";
inline constexpr const char* kEmaUpdates = "ema_updates";
inline constexpr const char* kEpochs = "epochs";

inline constexpr const char* kStrideList = "8,16,32";

// --- Format names: "<name>-<version>" ---
inline constexpr const char* kFormatNamespace = "auxft-";  // formats of ours; others (e.g. "pt") are foreign
inline constexpr const char* kWeightsFormat = "auxft-weights";
inline constexpr const char* kCheckpointFormat = "auxft-checkpoint";
inline constexpr const char* kFrozenFormat = "auxft-frozen";
inline constexpr const char* kTrainingStateFormat = "auxft-train-state";
// The versions this build writes (and the newest it reads).
inline constexpr int kWeightsVersion = 1;
inline constexpr int kCheckpointVersion = 1;
inline constexpr int kFrozenVersion = 1;
inline constexpr int kTrainingStateVersion = 2;

// --- Bounds on what metadata may ask for (checked before anything is sized from it) ---
inline constexpr int64_t kMaxClasses = 10000;
inline constexpr int64_t kMaxImageSize = 8192;

}  // namespace auxft::nn::ckpt
