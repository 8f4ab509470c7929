// What the trainer consumes: batches of letterboxed, augmented images with
// their boxes and, when the teacher is cached, the oracle targets of the
// images as served (a mirrored image comes with the mirrored image's target).
// Online targets are not in the batch: TrainingModel computes them.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "core/tensor.h"
#include "train/detection_loss.h"

namespace auxft::train {

struct TrainBatch {
  Tensor images;                    // [B, 3, S, S] float32 RGB in [0, 1]
  std::vector<TargetBox> targets;   // normalised to the S x S input
  Tensor oracle;                    // [B, C, h, w] float32 (cached teacher), or undefined
  std::vector<std::string> paths;   // source image of each row
};

class BatchSource {
 public:
  virtual ~BatchSource() = default;
  virtual int64_t batches_per_epoch() const = 0;
  virtual int64_t images() const = 0;
  // Deterministic order and augmentation for (seed, epoch).
  virtual void start_epoch(int64_t epoch) = 0;
  // Fills the next batch; false at the end of the epoch.
  virtual bool next(TrainBatch& batch) = 0;
};

}  // namespace auxft::train

#include <memory>

namespace auxft::train {

struct TrainOptions;
// The training (augment = opt.augment, shuffled) or validation (no
// augmentation, fixed order) source for a data.yaml split, augmented as
// plan_teacher(opt) says (train/teacher_policy.h; the training source prints
// its line), with oracle targets from opt.oracle_cache in cached mode. Throws naming the file on
// a missing split, a stale or missing cache entry, or an image/cache size mismatch.
// shard: a data-parallel rank's share (data/loader.h's shard_rank/shard_count;
// --batch is the global batch). Only rank 0 prints.
struct Shard {
  int rank = 0, count = 1;
};
std::unique_ptr<BatchSource> make_batch_source(const TrainOptions& opt, const std::string& split, bool training,
                                               Shard shard = {});

}  // namespace auxft::train
