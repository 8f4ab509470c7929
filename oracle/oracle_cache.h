// The oracle feature cache: per-image oracle features [C, H/14, W/14] in
// float16, computed once by `auxft cache-oracle` and memory-mapped by the
// training loader. On-disk format: docs/oracle_cache.md.
//
//   CACHE/manifest.json       configuration, image list, shard table
//   CACHE/shard-00000.bin     header + entry table + `shard_size` entries
//   ...
//
// Contract:
//  - Layout is a pure function of (configuration, sorted image list): image
//    i of the sorted keys goes to shard i / shard_size, slot i % shard_size;
//    neither shards nor manifest hold timestamps of the run. A resumed cache
//    is byte-identical to an uninterrupted one (same --batch; see the doc).
//  - Writes are atomic: a shard is written to a temp file, fsynced, renamed,
//    then the manifest is rewritten the same way. A killed run leaves only
//    complete shards (and temp files, removed by the next run); resuming
//    recomputes exactly the shards that are missing or whose images changed.
//  - Reads: OracleCache maps every shard read-only (mmap) and is safe to
//    share between loader threads. A missing or failed entry, an image
//    whose size or mtime changed since caching (stale), or an entry whose
//    checksum does not verify (checked the first time it is read in the
//    process) is a CacheError naming the image, the shard and the cache.
//  - Only regular files are opened (a FIFO or device is refused before it
//    can block), and the manifest names shards inside the cache folder only.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/tensor.h"
#include "data/files.h"
#include "data/yolo_dataset.h"
#include "oracle/oracle.h"

namespace auxft::oracle {

namespace fs = std::filesystem;

struct CacheError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// How images were turned into the oracle's input (recorded in the manifest):
// the training loader's resize_long_side + letterbox_square (data/transforms.h),
// i.e. long side to imgsz (ceil, no upscaling beyond it), centred (114,114,114)
// padding to a square imgsz canvas, RGB / 255.
struct CacheConfig {
  OracleInfo oracle;
  int imgsz = 672;
  // "linear": INTER_LINEAR, as the loader with augmentation (training) resizes;
  // "eval": INTER_AREA when shrinking, INTER_LINEAR when enlarging (no augmentation).
  std::string resize = "linear";
  int64_t shard_size = 64;
};

// One image to cache. key: the path relative to the data root when the image
// lies under it (portable), else the absolute path; size/mtime: stat at plan time.
struct CacheImage {
  std::string key;
  std::string path;
  int64_t size = 0;
  int64_t mtime_ns = 0;
  std::vector<std::string> splits;
};

// The cache key of an image for a data root (both made canonical).
std::string cache_key(const fs::path& image, const fs::path& root);
// File size and modification time (ns). Throws CacheError if it cannot stat.
void file_stamp(const std::string& path, int64_t& size, int64_t& mtime_ns);

// The images of the given splits of a data.yaml, deduplicated and sorted by
// key; yaml_opt as `auxft cache-oracle --allow-outside-root` sets it.
std::vector<CacheImage> plan_cache_images(const std::string& data_yaml, const std::vector<std::string>& splits,
                                          std::string* root_out = nullptr, const data::DataYamlOptions& yaml_opt = {});

// Loads an image as the oracle input (3, imgsz, imgsz) float32 RGB in [0,1];
// throws when it cannot. An exception about the image (CacheError, a decode
// error) marks its entry failed for good; one about the machine
// (std::bad_alloc, std::system_error such as too many open files, OpenCV's
// out-of-memory) stops the run with a CacheError instead, recording nothing,
// so that the next run retries the image.
using CacheImageLoader = std::function<Tensor(const CacheImage&)>;
CacheImageLoader default_cache_loader(const CacheConfig& cfg);

// The largest canvas a cache may be made at, and the largest shard file
// (shard_size entries): a typo such as --imgsz 14000 is refused upfront
// instead of creating multi-GB shards.
inline constexpr int kMaxCacheImgsz = 2048;
inline constexpr uint64_t kMaxShardBytes = uint64_t{4} << 30;  // 4 GiB
// Bounds of the numbers a manifest or shard header may hold (issue 15): the
// largest DINOv2 width is 1536, a grid side is at most kMaxCacheImgsz / 14,
// the CLI's --shard-size is at most 10^6. Within them no size computed from a
// manifest can overflow 64 bits, and a crafted manifest is refused by key.
inline constexpr int64_t kMaxCacheChannels = 4096;
inline constexpr int64_t kMaxCacheGrid = kMaxCacheImgsz / 14;  // 146 cells per side
inline constexpr int64_t kMaxCacheShardSize = int64_t{1} << 20;
inline constexpr int64_t kMaxCacheEntries = 100000000;
// Throws CacheError unless imgsz is a positive multiple of the oracle's patch
// of at most kMaxCacheImgsz, the channels and grid are within the bounds
// above, shard_size is in [1, kMaxCacheShardSize] with a shard of at most
// kMaxShardBytes, and resize is "linear" or "eval".
void check_cache_config(const CacheConfig& cfg);

struct CacheWriteOptions {
  int batch = 1;        // images per oracle call (within a shard)
  bool progress = true;  // progress bar with ETA on stderr
  bool overwrite = false;  // start over when the existing cache has another configuration
  std::string data_yaml, data_root;  // recorded in the manifest
  std::vector<std::string> splits;
  CacheImageLoader load;  // default: default_cache_loader(cfg)
  // Test hook: called after each computed image with the number computed so
  // far in this run; throwing from it simulates a crash mid-shard.
  std::function<void(int64_t)> after_image;
};

struct CacheWriteReport {
  int64_t images = 0, computed = 0, reused = 0, failed = 0;
  int64_t corrupt = 0;  // entries of earlier runs whose checksum failed, recomputed (part of computed)
  int64_t shards = 0, shards_written = 0, shards_reused = 0;
  int64_t overflowed = 0;  // feature values beyond the float16 range (stored as +-inf)
  std::vector<std::string> failed_examples;  // "<image key>: <reason>" of the first few failed images, by key
  double seconds = 0;
  std::string summary() const;
};

// Creates or resumes the cache in dir. Entries of an earlier run are
// kept when their stamps and checksums verify; an entry whose checksum
// fails is recomputed (report.corrupt). Throws CacheError when dir holds a
// cache with another configuration (unless overwrite), on a transient
// failure (see CacheImageLoader; nothing is recorded for it), and when every
// image failed (the manifest is written first). Under mpirun (dist::world()
// of N > 1 ranks) every rank calls it with the same arguments: shard k is
// rank k % N's, rank 0 writes the manifest, and the report is the job's
// (oracle/oracle_cache_ranks.h); the caller aborts the job on an exception.
CacheWriteReport write_oracle_cache(const std::string& dir, const CacheConfig& cfg,
                                    const std::vector<CacheImage>& images, Oracle& oracle,
                                    const CacheWriteOptions& opt = {});

// Read side.
class OracleCache {
 public:
  // data_root: where the dataset lives now (default: the root recorded at
  // caching time); keys of queried paths are computed against it.
  static OracleCache open(const std::string& dir, const std::string& data_root = "");
  OracleCache() = default;

  const std::string& dir() const;
  const CacheConfig& config() const;
  int64_t channels() const;
  int64_t grid_h() const;
  int64_t grid_w() const;
  int64_t size() const;  // images in the manifest
  bool complete() const;  // every shard written

  // The cached features of an image: [C, h, w] float32 (flipped
  // horizontally when flip). check_stale: compare the file's size and mtime
  // with the manifest. Throws CacheError naming image and cache when the
  // entry is missing, failed or stale.
  Tensor get(const std::string& image_path, bool flip = false, bool check_stale = true) const;
  // The raw float16 entry (C*h*w values, CHW), valid while the cache lives.
  const uint16_t* raw(const std::string& image_path, bool check_stale = true) const;
  bool contains(const std::string& image_path) const;
  // Keys of entries whose source file changed or vanished.
  std::vector<std::string> stale() const;
  // Throws CacheError unless the cache was made by this oracle (name and
  // weights hash) at this image size.
  void check_compatible(const OracleInfo& oracle, int imgsz) const;

 private:
  struct Impl;
  std::shared_ptr<const Impl> impl_;
};


}  // namespace auxft::oracle
