#include "data/loader.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <sstream>
#include <system_error>
#include <utility>

#include "data/image.h"
#include "data/image_check.h"
#include "data/mosaic.h"
#include "data/random_perspective.h"
#include "data/seeding.h"
#include "util/threads.h"

namespace auxft::data {

namespace {

void check_augment_options(const AugmentOptions& a, int imgsz, bool has_oracle_hook) {
  auto num = [](double v) {
    std::ostringstream os;
    os << v;
    return os.str();
  };
  if (!(a.mosaic >= 0 && a.mosaic <= 1))
    throw std::invalid_argument("DataLoader: augment.mosaic must be in [0, 1], got " + num(a.mosaic));
  const std::pair<const char*, double> ranges[] = {{"degrees", a.degrees}, {"translate", a.translate},
                                                   {"scale", a.scale},     {"shear", a.shear},
                                                   {"perspective", a.perspective}};
  for (const auto& [name, v] : ranges)
    if (!std::isfinite(v) || v < 0)
      throw std::invalid_argument(std::string("DataLoader: augment.") + name + " must be finite and >= 0, got " +
                                  num(v));
  if (!a.enabled || (a.mosaic == 0 && !a.random_perspective)) return;
  if (a.mosaic > 0 && imgsz % 2)
    throw std::invalid_argument("DataLoader: augment.mosaic needs an even imgsz (the mosaic border is -imgsz/2), got " +
                                std::to_string(imgsz));
  if (has_oracle_hook)
    throw std::invalid_argument("DataLoader: augment.mosaic (" + num(a.mosaic) + ") and augment.random_perspective (" +
                                (a.random_perspective ? "on" : "off") +
                                ") cannot be used with an oracle hook: a cached target cannot follow pixels moved "
                                "between oracle cells; set mosaic 0 and random_perspective off, or compute the "
                                "teacher online on Batch::images");
}

}  // namespace

DataLoader::DataLoader(std::shared_ptr<const YoloDataset> dataset, LoaderOptions opt, OracleFn oracle)
    : ds_(std::move(dataset)), opt_(std::move(opt)), oracle_(std::move(oracle)) {
  if (!ds_) throw std::invalid_argument("DataLoader: no dataset");
  if (opt_.batch_size < 1 || opt_.imgsz < 1)
    throw std::invalid_argument("DataLoader: batch_size and imgsz must be >= 1");
  if (opt_.shard_count < 1 || opt_.shard_rank < 0 || opt_.shard_rank >= opt_.shard_count ||
      opt_.batch_size % opt_.shard_count != 0)
    throw std::invalid_argument("DataLoader: shard " + std::to_string(opt_.shard_rank) + " of " +
                                std::to_string(opt_.shard_count) + " does not split batch_size " +
                                std::to_string(opt_.batch_size) + " evenly");
  util::checked_thread_count(opt_.workers, "DataLoader: workers");
  check_augment_options(opt_.augment, opt_.imgsz, static_cast<bool>(oracle_));
  if (opt_.indices.empty()) {
    base_.resize(ds_->size());
    for (size_t i = 0; i < base_.size(); ++i) base_[i] = static_cast<int64_t>(i);
  } else {
    for (int64_t i : opt_.indices)
      if (i < 0 || i >= static_cast<int64_t>(ds_->size()))
        throw std::invalid_argument("DataLoader: index " + std::to_string(i) + " outside the dataset of " +
                                    std::to_string(ds_->size()));
    base_ = opt_.indices;
  }
  start_workers();
}

void DataLoader::start_workers() {
  try {
    for (int t = 0; t < opt_.workers; ++t) workers_.emplace_back([this] { worker_loop(); });
  } catch (const std::system_error& e) {
    // The system refused a thread (ulimit, memory): stop the ones started, or
    // their destructors would std::terminate, and say how far it got.
    const size_t started = workers_.size();
    stop_workers();
    throw std::runtime_error("DataLoader: cannot start worker " + std::to_string(started + 1) + " of " +
                             std::to_string(opt_.workers) + ": " + e.what());
  }
}

void DataLoader::stop_workers() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_ = true;
  }
  cv_.notify_all();
  for (auto& t : workers_) t.join();
  workers_.clear();
}

DataLoader::~DataLoader() { stop_workers(); }

int64_t DataLoader::batches_per_epoch() const {
  const int64_t n = images(), b = opt_.batch_size;
  return opt_.drop_last ? n / b : (n + b - 1) / b;
}

std::vector<int64_t> DataLoader::epoch_order(int64_t epoch) const {
  std::vector<int64_t> order = base_;
  if (opt_.shuffle) {
    // Our own Fisher-Yates: std::shuffle's algorithm differs between libraries.
    Generator g(mix_seed(opt_.seed ^ 0x5EED0DE5ull, static_cast<uint64_t>(epoch)));
    for (size_t i = order.size(); i > 1; --i) std::swap(order[i - 1], order[g.randint(i)]);
  }
  return order;
}

struct DataLoader::Item {
  cv::Mat canvas;
  std::vector<Box> boxes;
  ImageInfo info;
  Tensor target;
};

cv::Mat DataLoader::read_or_skip(const Sample& s) const {
  // check_image_file catches truncated files that libjpeg would decode
  // with grey rows; read_image (data/image.h) reports undecodable ones.
  std::string why = check_image_file(s.image);
  cv::Mat img;
  if (why.empty()) {
    try {
      img = read_image(s.image);
    } catch (const std::exception& e) {
      why = e.what();
    }
  } else {
    why = s.image + ": " + why;
  }
  if (!why.empty()) {
    std::lock_guard<std::mutex> lock(skip_mu_);
    if (skipped_.insert(why).second) std::fprintf(stderr, "warning: %s (image skipped)\n", why.c_str());
    return {};
  }
  return img;
}

void DataLoader::augment_geometry(const cv::Mat& img, const Sample& s, Item& it, Generator& g) const {
  const AugmentOptions& aug = opt_.augment;
  const int S = opt_.imgsz;
  const bool mosaic = aug.mosaic > 0 && !(g.uniform() > aug.mosaic);  // ultralytics: skip if U(0,1) > p
  PerspectiveOptions jitter{aug.degrees, aug.translate, aug.scale, aug.shear, aug.perspective};
  if (!aug.random_perspective) jitter = {0, 0, 0, 0, 0};  // the mosaic's centre crop only
  if (mosaic) {
    std::array<MosaicTile, 4> tiles;
    tiles[0] = {resize_long_side(img, S, true), s.boxes};
    for (int k = 0; k < 3; ++k) it.info.mosaic_partners.push_back(base_[g.randint(base_.size())]);
    const MosaicCentre centre = draw_mosaic_centre(S, g);
    for (int k = 0; k < 3; ++k) {
      const Sample& p = (*ds_)[static_cast<size_t>(it.info.mosaic_partners[static_cast<size_t>(k)])];
      const cv::Mat pimg = read_or_skip(p);
      if (!pimg.empty()) tiles[static_cast<size_t>(k + 1)] = {resize_long_side(pimg, S, true), p.boxes};
    }
    const MosaicCanvas m = mosaic4(tiles, S, centre);
    Letterbox& lb = it.info.letterbox;
    lb.resized_w = tiles[0].image.cols, lb.resized_h = tiles[0].image.rows, lb.size = S;
    const Warped w = random_perspective(m.image, m.boxes, -S / 2, jitter, g);
    it.canvas = w.image;
    it.boxes = to_normalised_boxes(w.boxes, S, S);
    it.info.mosaic = it.info.warped = true;
    return;
  }
  it.canvas = letterbox_square(resize_long_side(img, S, true), S, it.info.letterbox);
  it.boxes = boxes_to_canvas(s.boxes, it.info.letterbox);
  if (!aug.random_perspective) return;
  const Warped w = random_perspective(it.canvas, to_pixel_boxes(it.boxes, S, S), 0, jitter, g);
  it.canvas = w.image;
  it.boxes = to_normalised_boxes(w.boxes, S, S);
  it.info.warped = true;
}

bool DataLoader::build_item(int64_t idx, int64_t epoch, Item& it) const {
  const Sample& s = (*ds_)[static_cast<size_t>(idx)];
  const cv::Mat img = read_or_skip(s);
  if (img.empty()) return false;
  const int S = opt_.imgsz;
  const AugmentOptions& aug = opt_.augment;
  it.info.path = s.image;
  it.info.index = idx;
  it.info.letterbox.orig_w = img.cols;
  it.info.letterbox.orig_h = img.rows;
  if (!aug.enabled) {
    it.canvas = letterbox_square(resize_long_side(img, S, false), S, it.info.letterbox);
    it.boxes = boxes_to_canvas(s.boxes, it.info.letterbox);
    return true;
  }
  // One generator per (seed, epoch, sample): the same draws whichever worker
  // builds the batch; draw order in loader.h.
  Generator g(mix_seed(mix_seed(opt_.seed, static_cast<uint64_t>(epoch)), static_cast<uint64_t>(idx)));
  augment_geometry(img, s, it, g);
  if (aug.hsv) hsv_jitter(it.canvas, aug.hsv_h, aug.hsv_s, aug.hsv_v, g);
  if (g.uniform() < aug.fliplr) {
    hflip_image(it.canvas);
    hflip_boxes(it.boxes);
    it.info.flipped = true;
  }
  return true;
}

Batch DataLoader::build_batch(const std::vector<int64_t>& indices, int64_t epoch) const {
  std::vector<Item> items;
  items.reserve(indices.size());
  const int S = opt_.imgsz;
  for (int64_t idx : indices) {
    Item it;
    if (!build_item(idx, epoch, it)) continue;
    if (oracle_) {
      const Sample& s = (*ds_)[static_cast<size_t>(idx)];
      it.target = oracle_(idx, s, it.info.flipped);
      if (!it.target.defined() || it.target.dim() != 3)
        throw std::invalid_argument("DataLoader: oracle target of " + s.image + " must be [C, h, w], got " +
                                    (it.target.defined() ? shape_str(it.target.shape()) : std::string("nothing")));
    }
    items.push_back(std::move(it));
  }

  Batch b;
  const int64_t B = static_cast<int64_t>(items.size());
  if (B == 0) return b;
  b.images = Tensor::empty({B, 3, S, S});
  float* px = b.images.data<float>();
  for (int64_t i = 0; i < B; ++i) {
    Item& it = items[static_cast<size_t>(i)];
    const Tensor chw = image_to_tensor(it.canvas);  // [1, 3, S, S] RGB / 255 (data/image.h)
    std::memcpy(px + i * 3 * S * S, chw.data<float>(), sizeof(float) * 3 * S * S);
    for (const Box& box : it.boxes) b.boxes.push_back({i, box.cls, box.cx, box.cy, box.w, box.h});
    b.info.push_back(std::move(it.info));
  }
  if (oracle_) {
    const Shape chw = items[0].target.shape();
    const int64_t n = numel_of(chw);
    b.oracle = Tensor::empty({B, chw[0], chw[1], chw[2]});
    for (int64_t i = 0; i < B; ++i) {
      const Tensor& t = items[static_cast<size_t>(i)].target;
      if (t.shape() != chw)
        throw std::invalid_argument("DataLoader: oracle targets differ in shape within a batch: " + shape_str(chw) +
                                    " (" + items[0].info.path + ") vs " + shape_str(t.shape()) + " (" +
                                    b.info[static_cast<size_t>(i)].path + ")");
      const Tensor f = t.dtype() == DType::f32 ? (t.is_contiguous() ? t : t.contiguous_copy()) : t.to(DType::f32);
      std::memcpy(b.oracle.data<float>() + i * n, f.data<float>(), static_cast<size_t>(n) * sizeof(float));
    }
  }
  return b;
}

void DataLoader::start_epoch(int64_t epoch) {
  std::vector<int64_t> order = epoch_order(epoch);
  {
    std::lock_guard<std::mutex> lock(mu_);
    ++generation_;
    epoch_ = epoch;
    order_ = std::move(order);
    num_batches_ = batches_per_epoch();
    next_job_ = consumed_ = 0;
    ready_.clear();
    error_ = nullptr;
    started_ = true;
  }
  cv_.notify_all();
}

std::vector<int64_t> DataLoader::batch_indices(int64_t k) const {
  const int64_t B = opt_.batch_size, n = static_cast<int64_t>(order_.size());
  const int64_t share = B / opt_.shard_count;  // the trainer refuses a batch the ranks do not divide
  const int64_t begin = std::min(n, k * B + opt_.shard_rank * share);
  const int64_t end = std::min(n, opt_.shard_count == 1 ? k * B + B : begin + share);
  return {order_.begin() + begin, order_.begin() + end};
}

void DataLoader::worker_loop() {
  const int64_t window = std::max({opt_.prefetch, opt_.workers, 1});
  std::unique_lock<std::mutex> lock(mu_);
  for (;;) {
    cv_.wait(lock, [&] { return stop_ || (started_ && next_job_ < num_batches_ && next_job_ < consumed_ + window); });
    if (stop_) return;
    const int64_t k = next_job_++;
    const uint64_t gen = generation_;
    const int64_t epoch = epoch_;
    const std::vector<int64_t> idx = batch_indices(k);
    lock.unlock();
    Batch batch;
    std::exception_ptr err;
    try {
      batch = build_batch(idx, epoch);
    } catch (...) {
      err = std::current_exception();
    }
    lock.lock();
    if (gen != generation_) continue;  // a restarted epoch: drop the stale batch
    if (err && !error_) error_ = err;
    ready_.emplace(k, std::move(batch));
    cv_.notify_all();
  }
}

bool DataLoader::next(Batch& out) {
  bool started;
  {
    std::lock_guard<std::mutex> lock(mu_);
    started = started_;
  }
  if (!started) start_epoch(0);
  std::unique_lock<std::mutex> lock(mu_);
  for (;;) {
    if (consumed_ >= num_batches_) return false;
    const int64_t k = consumed_;
    if (workers_.empty()) {
      const std::vector<int64_t> idx = batch_indices(k);
      const int64_t epoch = epoch_;
      ++consumed_;
      lock.unlock();
      Batch b = build_batch(idx, epoch);
      lock.lock();
      if (b.size() == 0) continue;
      out = std::move(b);
      return true;
    }
    cv_.wait(lock, [&] { return error_ != nullptr || ready_.count(k) > 0; });
    if (error_) {
      std::exception_ptr e = error_;
      error_ = nullptr;
      std::rethrow_exception(e);
    }
    Batch b = std::move(ready_[k]);
    ready_.erase(k);
    ++consumed_;
    cv_.notify_all();
    if (b.size() == 0) continue;
    out = std::move(b);
    return true;
  }
}

std::vector<std::string> DataLoader::skipped() const {
  std::lock_guard<std::mutex> lock(skip_mu_);
  return {skipped_.begin(), skipped_.end()};
}

}  // namespace auxft::data
