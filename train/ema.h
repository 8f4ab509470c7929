// Weight averaging over a model's named tensors (parameters and buffers).
//
// BlendEma is the AuXFT reference's "EMA": every `every` steps, for each
// tensor whose name contains none of the `free` substrings (default: the
// class branch "model.22.cv3" and the translator "fmap"/"translator"),
// shadow <- keep * shadow + (1 - keep) * live; for the others shadow <- live;
// then the shadow is written back into the live model (keep = 0.6).
//
// ModelEma is ultralytics': decay d(u) = 0.9999 (1 - exp(-u / 2000)) after
// u updates, shadow <- d shadow + (1 - d) live every step; the live model is
// untouched (the shadow is what gets validated and saved).
#pragma once

#include <string>
#include <utility>
#include <vector>

#include "core/tensor.h"

namespace auxft::train {

using NamedTensors = std::vector<std::pair<std::string, Tensor>>;

class BlendEma {
 public:
  BlendEma(const NamedTensors& live, double keep = 0.6, int every = 10,
           std::vector<std::string> free = {"model.22.cv3", "fmap", "translator"});
  // Call after every optimizer step with the number of steps taken so far.
  void update(const NamedTensors& live, int64_t step);
  const NamedTensors& shadow() const { return shadow_; }
  NamedTensors& shadow() { return shadow_; }

 private:
  NamedTensors shadow_;
  double keep_;
  int every_;
  std::vector<std::string> free_;
};

class ModelEma {
 public:
  explicit ModelEma(const NamedTensors& live, double decay = 0.9999, double tau = 2000.0);
  void update(const NamedTensors& live);
  double current_decay() const;
  const NamedTensors& shadow() const { return shadow_; }
  NamedTensors& shadow() { return shadow_; }
  int64_t updates() const { return updates_; }
  void set_updates(int64_t u) { updates_ = u; }

 private:
  NamedTensors shadow_;
  double decay_, tau_;
  int64_t updates_ = 0;
};

}  // namespace auxft::train
