// make_batch_source: the trainer's view of a data.yaml split through the
// multithreaded DataLoader (data/loader.h), augmented as the teacher allows
// (train/teacher_policy.h), with oracle targets read from the oracle feature
// cache in cached mode (online targets are computed by TrainingModel).
#include <cstdio>
#include <memory>
#include <stdexcept>

#include "data/loader.h"
#include "data/yolo_dataset.h"
#include "train/batch_source.h"
#include "oracle/oracle_targets.h"
#include "train/teacher_policy.h"
#include "train/trainer.h"
#include "util/threads.h"

namespace auxft::train {
namespace {

class LoaderSource : public BatchSource {
 public:
  LoaderSource(std::shared_ptr<const data::YoloDataset> ds, data::LoaderOptions lo, data::OracleFn oracle)
      : loader_(std::move(ds), std::move(lo), std::move(oracle)) {}
  int64_t batches_per_epoch() const override { return cap_ > 0 ? std::min(cap_, loader_.batches_per_epoch()) : loader_.batches_per_epoch(); }
  int64_t images() const override { return loader_.images(); }
  void start_epoch(int64_t epoch) override {
    loader_.start_epoch(epoch);
    served_ = 0;
    if (loader_.options().shard_count > 1) order_ = loader_.epoch_order(epoch);
  }
  bool next(TrainBatch& b) override {
    if (served_ >= batches_per_epoch()) return false;
    data::Batch raw;
    if (!loader_.next(raw)) return false;
    check_share(raw);
    ++served_;
    b.images = raw.images;
    b.oracle = raw.oracle;
    b.targets.clear();
    for (const data::BatchBox& x : raw.boxes) b.targets.push_back({x.batch_index, x.cls, x.cx, x.cy, x.w, x.h});
    b.paths.clear();
    for (const auto& i : raw.info) b.paths.push_back(i.path);
    return true;
  }
  int64_t cap_ = 0;

 private:
  // Data-parallel: the loader leaves out a batch with no readable image, which
  // would put this rank one batch ahead of the others; stop instead.
  void check_share(const data::Batch& raw) const {
    const data::LoaderOptions& lo = loader_.options();
    if (lo.shard_count == 1) return;
    const int64_t share = lo.batch_size / lo.shard_count;
    const size_t first = static_cast<size_t>(served_ * lo.batch_size + lo.shard_rank * share);
    for (size_t i = first; i < first + static_cast<size_t>(share) && i < order_.size(); ++i)
      if (order_[i] == raw.info.front().index) return;
    throw std::runtime_error("train: rank " + std::to_string(lo.shard_rank) + ": no image of its share of batch " +
                             std::to_string(served_ + 1) + " could be read (see the warnings above); "
                             "data-parallel training needs a readable image per rank and batch");
  }
  data::DataLoader loader_;
  int64_t served_ = 0;
  std::vector<int64_t> order_;  // the epoch's global order (data-parallel only)
};

}  // namespace

std::unique_ptr<BatchSource> make_batch_source(const TrainOptions& opt, const std::string& split, bool training,
                                               Shard shard) {
  const data::DataYaml yaml = data::DataYaml::load(opt.data, {.allow_outside_root = opt.allow_outside_root});
  data::ScanOptions so;
  so.prefix = split;
  auto ds = std::make_shared<data::YoloDataset>(data::YoloDataset::from_yaml(yaml, split, so));
  if (ds->empty()) throw std::runtime_error(opt.data + ": split '" + split + "' has no images");
  data::LoaderOptions lo;
  lo.imgsz = static_cast<int>(opt.imgsz);
  lo.batch_size = static_cast<int>(opt.batch);
  lo.shuffle = training;
  lo.drop_last = training && opt.drop_last;  // the reference drops the last partial training batch
  lo.seed = opt.seed;
  lo.shard_rank = shard.rank;
  lo.shard_count = shard.count;
  lo.workers = util::checked_thread_count(opt.workers, "train: workers");  // not a silent narrowing
  const TeacherPlan plan = plan_teacher(opt);
  if (training) {
    lo.augment = plan.augment;
    if (shard.rank == 0) std::fprintf(stderr, "train: %s\n", plan.line.c_str());
  }
  data::OracleFn oracle;
  if (plan.mode == TeacherMode::cached) oracle = oracle::make_oracle_targets(opt.oracle_cache, *ds, split, opt.imgsz);
  auto src = std::make_unique<LoaderSource>(ds, lo, oracle);
  if (training) src->cap_ = opt.max_batches;
  return src;
}

}  // namespace auxft::train
