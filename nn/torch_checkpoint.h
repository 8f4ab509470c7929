// A torch.save file read without Python: its zip (nn/torch_zip.h), its
// pickle run by the restricted unpickler (nn/torch_pickle.h), and the
// tensors of a state dict rebuilt from the raw storages.
//
// Tensors come out as auxft stores weights: every floating type (float16,
// bfloat16, float32, float64) as f32 (float16/bfloat16 widen exactly,
// float64 rounds to nearest), int64 as i64; views (offsets, strides, storages
// shared between tensors) are gathered into contiguous copies. A tensor of
// another dtype, a view reaching past its storage, or a storage entry missing
// from the archive throws std::runtime_error naming the file and the tensor.
#pragma once

#include <string>

#include "nn/module.h"
#include "nn/torch_pickle.h"
#include "nn/torch_zip.h"

namespace auxft::nn {

class TorchCheckpoint {
 public:
  explicit TorchCheckpoint(const std::string& path);

  const std::string& path() const { return zip_.path(); }
  const PyValue& root() const { return *pickle_.root; }

  Tensor tensor(const PyValue& t, const std::string& name) const;
  // What Module.state_dict() returns for a module record (its _parameters,
  // its persistent _buffers, then its _modules, recursively, "a.b.name"), or,
  // for a dict, its tensor-valued entries in order. `what` names it in errors.
  NamedTensors state_dict(const PyValue& module_or_dict, const std::string& what) const;

  static bool is_module(const PyValue& v);       // an object whose __dict__ has _modules
  static bool is_tensor_dict(const PyValue& v);  // a non-empty dict whose values are all tensors

 private:
  void visit_module(const PyValue& m, const std::string& prefix, int depth, NamedTensors& out) const;

  TorchZip zip_;
  Pickle pickle_;
};

}  // namespace auxft::nn
