// DataLoader: batches of letterboxed (or mosaic / warped) images (+ boxes,
// + optional oracle targets) from a YoloDataset, decoded on worker threads
// with prefetch.
//
// Contract:
//  - Deterministic for (seed, epoch): the order (a seeded Fisher-Yates
//    shuffle when shuffle is on) and every sample's augmentation (drawn from
//    a generator keyed by seed, epoch and dataset index) do not depend on the
//    number of workers, the prefetch depth or thread timing.
//  - Batches come in order; batch k holds order[k*B .. (k+1)*B). With
//    drop_last the final partial batch is left out.
//  - An unreadable or truncated image is reported once on stderr, listed in
//    skipped(), and left out of its batch (which is then smaller); a batch
//    with no readable image is not returned. An unreadable mosaic partner is
//    reported the same way and leaves its quadrant at 114.
//  - The oracle hook, when given, is called (from worker threads, so it must
//    be thread-safe) with the dataset index and sample of every image and
//    whether the loader mirrored it, and returns that image's target
//    [C, h, w] for the letterboxed image as served (e.g. from the oracle
//    cache; the hook knows how its oracle's features mirror). The loader
//    stacks them into Batch::oracle [B, C, h, w] float32.
//
// Augmentation (augment.enabled), the ultralytics v8_transforms order
// (yolov8.md §6.3), per sample:
//   [mosaic (p = augment.mosaic; data/mosaic.h) | resize + letterbox]
//   -> random perspective (data/random_perspective.h): after a mosaic always
//      (border -S/2 crops the 2S canvas to S; with random_perspective off all
//      its ranges are 0, a plain centre crop), otherwise only when
//      augment.random_perspective (border 0)
//   -> HSV (augment.hsv) -> horizontal flip (p = augment.fliplr).
// All draws come from one Generator(mix_seed(mix_seed(seed, epoch), index)),
// in this order: [mosaic > 0: u ~ U(0,1), a mosaic unless u > mosaic;
// mosaic: 3 partners (randint over the sample set), yc, xc] [warp: the 8
// RandomPerspective draws] [hsv: 3 gains] [flip: u ~ U(0,1)]. With mosaic 0
// and random_perspective off nothing is drawn before the HSV gains, so the
// batches are those of the letterbox + HSV + flip loader bit for bit.
// A cached target cannot follow pixels moved between oracle cells: the
// constructor refuses an oracle hook with augmentation enabled and mosaic > 0
// or random_perspective (compute the teacher on Batch::images instead).
#pragma once

#include <condition_variable>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "core/tensor.h"
#include "data/transforms.h"
#include "data/yolo_dataset.h"

namespace auxft::data {

struct LoaderOptions {
  int imgsz = 672;
  int batch_size = 16;
  bool shuffle = false;
  bool drop_last = false;
  uint64_t seed = 0;
  int workers = 2;   // 0: batches are built in next() on the calling thread; at most util::kMaxThreads
  int prefetch = 2;  // batches built ahead of the consumer
  AugmentOptions augment;
  std::vector<int64_t> indices;  // the samples (and base order) to use; empty = all
  // Data-parallel share: batch k holds only part shard_rank of shard_count
  // of the global batch order[k*B .. (k+1)*B) (B = batch_size, the GLOBAL
  // batch): its items [r*B/n, (r+1)*B/n). The order, the mosaic partners and
  // every sample's augmentation are those of the unsharded loader.
  int shard_rank = 0, shard_count = 1;
};

struct BatchBox {
  int64_t batch_index = 0;  // row in Batch::images
  int64_t cls = 0;
  float cx = 0, cy = 0, w = 0, h = 0;  // normalised to the imgsz x imgsz canvas
};

// What a served image is. Validation (never augmented) maps predictions back
// with `letterbox`; for augmented samples it is informational:
//  - mosaic: letterbox holds the sample's own file size and resized size,
//    padding 0 and size S; it does not map the canvas to the file (the canvas
//    is a crop of four images). warped is true.
//  - warped without mosaic: letterbox is that of the canvas before the warp.
//  - flipped: the final canvas (after mosaic / warp / HSV) was mirrored.
struct ImageInfo {
  std::string path;
  int64_t index = 0;   // in the dataset
  Letterbox letterbox; // sizes and padding, to map predictions back (auxft.md §6.6)
  bool flipped = false;
  bool mosaic = false;                    // a 2x2 mosaic with these partners (dataset indices)
  std::vector<int64_t> mosaic_partners;   // top right, bottom left, bottom right
  bool warped = false;                    // random perspective (or the mosaic crop) applied
};

struct Batch {
  Tensor images;                 // [B, 3, imgsz, imgsz] float32 RGB in [0, 1]
  std::vector<BatchBox> boxes;
  Tensor oracle;                 // [B, C, h, w] float32, undefined without a hook
  std::vector<ImageInfo> info;   // one per row
  int64_t size() const { return static_cast<int64_t>(info.size()); }
};

using OracleFn = std::function<Tensor(int64_t index, const Sample& sample, bool flipped)>;

class DataLoader {
 public:
  // Throws std::invalid_argument for bad sizes or workers outside
  // [0, util::kMaxThreads], std::runtime_error when a thread cannot start.
  DataLoader(std::shared_ptr<const YoloDataset> dataset, LoaderOptions opt, OracleFn oracle = {});
  ~DataLoader();
  DataLoader(const DataLoader&) = delete;
  DataLoader& operator=(const DataLoader&) = delete;

  int64_t images() const { return static_cast<int64_t>(base_.size()); }
  int64_t batches_per_epoch() const;
  // Starts (or restarts) an epoch; next() then returns its batches.
  void start_epoch(int64_t epoch);
  // The next batch of the current epoch; false at its end.
  bool next(Batch& out);
  // "path: reason" of every image left out so far.
  std::vector<std::string> skipped() const;
  const LoaderOptions& options() const { return opt_; }

  // The epoch's sample order (deterministic for seed and epoch).
  std::vector<int64_t> epoch_order(int64_t epoch) const;
  // Builds one batch from the given dataset indices (what the workers run).
  Batch build_batch(const std::vector<int64_t>& indices, int64_t epoch) const;

 private:
  struct Item;
  // The served canvas, boxes and info of one sample; false if its image is unreadable.
  bool build_item(int64_t idx, int64_t epoch, Item& it) const;
  // Mosaic or warp (the geometric steps before HSV); draws from g.
  void augment_geometry(const cv::Mat& img, const Sample& s, Item& it, Generator& g) const;
  // Reads an image; reports it (once) and returns an empty Mat when it cannot.
  cv::Mat read_or_skip(const Sample& s) const;
  // The dataset indices of batch k of order_ (this loader's share of it). Caller holds mu_.
  std::vector<int64_t> batch_indices(int64_t k) const;
  void worker_loop();
  void start_workers();  // throws (after joining the ones started) if the system refuses a thread
  void stop_workers();

  std::shared_ptr<const YoloDataset> ds_;
  LoaderOptions opt_;
  OracleFn oracle_;
  std::vector<int64_t> base_;

  // Epoch state, guarded by mu_.
  mutable std::mutex mu_;
  std::condition_variable cv_;
  uint64_t generation_ = 0;   // bumped by start_epoch; stale results are dropped
  int64_t epoch_ = 0;
  std::vector<int64_t> order_;
  int64_t num_batches_ = 0, next_job_ = 0, consumed_ = 0;
  std::map<int64_t, Batch> ready_;
  bool started_ = false, stop_ = false;
  std::exception_ptr error_;
  std::vector<std::thread> workers_;

  mutable std::mutex skip_mu_;
  mutable std::set<std::string> skipped_;
};

}  // namespace auxft::data
