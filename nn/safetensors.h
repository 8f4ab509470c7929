// safetensors weights files (https://huggingface.co/docs/safetensors):
//   [u64 little-endian N][N bytes of JSON header][raw little-endian data]
// The header maps each tensor name to {"dtype", "shape", "data_offsets":
// [begin, end)} (offsets relative to the start of the data), plus an optional
// "__metadata__" object of string -> string.
//
// Reading converts F32, F16, BF16 and F64 tensors to the requested floating
// dtype and keeps I64 as i64 (num_batches_tracked). Writing stores f32 as F32,
// f64 as F64 and i64 as I64, in the given order, the header padded with
// spaces to a multiple of 8 (as the reference writer), through a temporary
// file renamed into place, so a crash never leaves a half-written file.
//
// Every defect of a file (too short, a header length beyond the file,
// malformed JSON, a missing or ill-typed field, an unknown dtype, offsets out
// of range, overlapping, leaving gaps or trailing bytes, or not matching the
// shape; a header over 100 MB, safetensors' own limit) throws
// std::runtime_error("safetensors: <path>: <what>"); nothing is read out of
// bounds.
#pragma once

#include <map>
#include <string>

#include "core/tensor.h"
#include "nn/module.h"

namespace auxft::nn {

inline constexpr uint64_t kMaxSafetensorsHeaderBytes = 100'000'000;  // safetensors' MAX_HEADER_SIZE

struct SafetensorsFile {
  NamedTensors tensors;  // in data-offset order
  std::map<std::string, std::string> metadata;
  const Tensor* find(const std::string& name) const;
};

SafetensorsFile read_safetensors(const std::string& path, DType float_dtype = DType::f32);
void write_safetensors(const std::string& path, const NamedTensors& tensors,
                       const std::map<std::string, std::string>& metadata = {});

// A module's state dict to/from a file. load_weights is strict unless mode is
// partial (see Module::load_state_dict); it returns the file's metadata.
void save_weights(const Module& m, const std::string& path, const std::map<std::string, std::string>& metadata = {});
std::map<std::string, std::string> load_weights(Module& m, const std::string& path, LoadMode mode = LoadMode::strict,
                                                LoadReport* report = nullptr);

}  // namespace auxft::nn
