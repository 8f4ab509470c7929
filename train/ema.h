// Weight averaging over a model's named tensors (parameters and buffers),
// behind one interface: the trainer holds one Ema (make_ema) and calls
// update() after every optimizer step; validation swaps the shadow in through
// an EmaSwapGuard; checkpoints save shadow() as "ema/<name>" and updates() as
// the metadata "ema_updates":
//   step:      ema->update(model.state_dict(), steps_taken);
//   validate:  EmaSwapGuard guard(*ema, model.state_dict());
//   save:      st.ema = ema->shadow(); st.meta["ema_updates"] = std::to_string(ema->updates());
//   resume:    ema->restore_shadow(st.ema, file);
//              if (ema->keeps_update_count()) ema->set_updates(meta_int(st.meta, "ema_updates", file));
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
//
// NoEma keeps nothing: its shadow is empty, so nothing is saved or checked.
//
// `fixed` names the tensors a run never changes (--train-only: the frozen
// parameters, and the buffers of a detector kept in eval mode). BlendEma and
// ModelEma leave them alone: their shadow stays equal to the live tensor, so
// the blend would be the identity but for float rounding (0.6 x + 0.4 x is
// not always x), which would move weights that must stay bit for bit.
//
// The shadow tensors are views into one flat allocation (one per Ema), in the
// order of the live list; i64 tensors (e.g. BN's num_batches_tracked) are
// copied, never averaged.
#pragma once

#include <cstdint>
#include <memory>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "core/tensor.h"
#include "nn/checkpoint_keys.h"

namespace auxft::train {

using NamedTensors = std::vector<std::pair<std::string, Tensor>>;

class Ema {
 public:
  virtual ~Ema();
  // Call after every optimizer step with the number of steps taken so far.
  // `live` must list the same names and shapes, in the same order, as the
  // list the Ema was made from (throws std::invalid_argument otherwise).
  virtual void update(const NamedTensors& live, int64_t step) = 0;
  virtual const NamedTensors& shadow() const = 0;
  virtual NamedTensors& shadow() = 0;
  // True when validation and the saved weights use the shadow (ModelEma);
  // BlendEma writes its shadow into the live model itself and NoEma keeps none.
  virtual bool evaluates_shadow() const = 0;

  // ---- checkpoint state ---------------------------------------------------
  // The update count saved as the metadata "ema_updates" (0 for the kinds
  // that keep none), and whether resume must read it back.
  virtual int64_t updates() const { return 0; }
  virtual bool keeps_update_count() const { return false; }
  virtual void set_updates(int64_t) {}
  // Copies a saved shadow ("ema/<name>" without the prefix, any floating
  // dtype) into this one; throws std::runtime_error naming `file` when the
  // count or a name differs. NoEma ignores what was saved.
  virtual void restore_shadow(const NamedTensors& saved, const std::string& file);
};

class BlendEma : public Ema {
 public:
  // The reference pre-training's free tensors: the class branch and the Translator.
  static std::vector<std::string> pretraining_free() {
    return {nn::ckpt::kClassBranchPrefix, nn::ckpt::kTranslatorPrefix, "translator"};
  }
  BlendEma(const NamedTensors& live, double keep = 0.6, int every = 10,
           std::vector<std::string> free = pretraining_free(), const std::set<std::string>& fixed = {});
  void update(const NamedTensors& live, int64_t step) override;
  const NamedTensors& shadow() const override { return shadow_; }
  NamedTensors& shadow() override { return shadow_; }
  bool evaluates_shadow() const override { return false; }

 private:
  NamedTensors shadow_;
  std::vector<bool> is_free_;  // per tensor: copied, not blended
  std::vector<bool> is_fixed_;  // per tensor: never touched
  double keep_;
  int every_;
};

class ModelEma : public Ema {
 public:
  explicit ModelEma(const NamedTensors& live, double decay = 0.9999, double tau = 2000.0,
                    const std::set<std::string>& fixed = {});
  void update(const NamedTensors& live, int64_t step) override;  // `step` is not used: one update per call
  void update(const NamedTensors& live);
  double current_decay() const;
  const NamedTensors& shadow() const override { return shadow_; }
  NamedTensors& shadow() override { return shadow_; }
  bool evaluates_shadow() const override { return true; }
  int64_t updates() const override { return updates_; }
  bool keeps_update_count() const override { return true; }
  void set_updates(int64_t u) override { updates_ = u; }

 private:
  NamedTensors shadow_;
  std::vector<bool> is_fixed_;
  double decay_, tau_;
  int64_t updates_ = 0;
};

class NoEma : public Ema {
 public:
  void update(const NamedTensors&, int64_t) override {}
  const NamedTensors& shadow() const override { return shadow_; }
  NamedTensors& shadow() override { return shadow_; }
  bool evaluates_shadow() const override { return false; }
  void restore_shadow(const NamedTensors&, const std::string&) override {}

 private:
  NamedTensors shadow_;  // always empty
};

// What a run's EMA covers (--train-only head and translator; the defaults: pre-training).
struct EmaScope {
  std::set<std::string> fixed;  // the tensors the run never changes (see above)
  bool blend_all = false;       // BlendEma: no free tensors (the reference's fine-tune blends cv3 too)
  // BlendEma: average BN running_mean/running_var too, as the reference does
  // (--ema-blend-bn). Off by default: the statistics are then copied from the
  // live model at each blend, like the free tensors. Averaging them makes the
  // running statistics converge ~3.4x slower (per 10 steps the old statistics
  // keep 0.6 + 0.4 * 0.97^10 = 0.90 of their weight instead of 0.74) and lag
  // the weights they describe; from scratch that leaves eval mode unusable
  // long after training mode has learned (docs/train.md, "EMA modes").
  bool blend_bn_statistics = false;
};

// kind: "blend" | "model" | "none" (the --ema choices); the defaults above.
// Throws std::invalid_argument naming an unknown kind.
std::unique_ptr<Ema> make_ema(const std::string& kind, const NamedTensors& live, const EmaScope& scope = {});

// While alive, the live tensors hold the shadow's values when
// ema.evaluates_shadow() (and are untouched otherwise); the destructor puts
// the live values back, also when an exception unwinds the scope.
class EmaSwapGuard {
 public:
  EmaSwapGuard(const Ema& ema, NamedTensors live);
  ~EmaSwapGuard();
  EmaSwapGuard(const EmaSwapGuard&) = delete;
  EmaSwapGuard& operator=(const EmaSwapGuard&) = delete;

 private:
  NamedTensors live_;
  std::vector<Tensor> saved_;  // the live values, empty when nothing was swapped
};

}  // namespace auxft::train
