// The plan of an oracle cache (oracle/oracle_cache.h): the image list of a
// dataset's splits, the default image loader (the training loader's steps)
// and the check of a cache configuration; and the write report's summary.
#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <cstdio>
#include <map>
#include <sstream>

#include "core/ops/ops.h"
#include "data/image.h"
#include "data/image_check.h"
#include "data/transforms.h"
#include "data/yolo_dataset.h"
#include "oracle/oracle_cache_format.h"

namespace auxft::oracle {

using namespace cache_format;

using data::check_image_file;
using data::DataYaml;
using data::image_to_tensor;
using data::Letterbox;
using data::letterbox_square;
using data::resize_long_side;
using data::Sample;
using data::ScanOptions;
using data::YoloDataset;

std::string CacheWriteReport::summary() const {
  std::ostringstream os;
  os << images << " images in " << shards << " shards: " << computed << " computed, " << reused << " kept from an "
     << "earlier run, " << failed << " failed; " << shards_written << " shards written, " << shards_reused << " kept";
  if (corrupt) os << "; " << corrupt << " recomputed (checksum mismatch)";
  if (overflowed) os << "; " << overflowed << " values beyond the float16 range stored as inf";
  return os.str();
}

std::vector<CacheImage> plan_cache_images(const std::string& data_yaml, const std::vector<std::string>& splits,
                                          std::string* root_out, const data::DataYamlOptions& yaml_opt) {
  const DataYaml yaml = DataYaml::load(data_yaml, yaml_opt);
  const std::string root = fs::weakly_canonical(yaml.root).string();
  if (root_out) *root_out = root;
  std::map<std::string, CacheImage> by_key;
  ScanOptions scan;
  scan.labels.lenient = true;  // labels do not matter here
  scan.labels.max_warnings = 0;
  scan.quiet = true;
  for (const auto& split : splits) {
    if (!yaml.has_split(split)) throw CacheError(data_yaml + ": no split '" + split + "'");
    const YoloDataset ds = YoloDataset::from_yaml(yaml, split, scan);
    for (const Sample& s : ds.samples()) {
      const std::string key = cache_key(s.image, root);
      auto [it, fresh] = by_key.try_emplace(key);
      CacheImage& im = it->second;
      if (fresh) {
        im.key = key;
        im.path = s.image;
        file_stamp(s.image, im.size, im.mtime_ns);
      }
      if (std::find(im.splits.begin(), im.splits.end(), split) == im.splits.end()) im.splits.push_back(split);
    }
  }
  std::vector<CacheImage> out;
  out.reserve(by_key.size());
  for (auto& [k, im] : by_key) out.push_back(std::move(im));  // std::map: sorted by key
  return out;
}

CacheImageLoader default_cache_loader(const CacheConfig& cfg) {
  const int S = cfg.imgsz;
  const bool linear = cfg.resize == "linear";
  return [S, linear](const CacheImage& im) {
    // The training loader's steps (data/loader.cpp): check, decode, resize, letterbox.
    const std::string why = check_image_file(im.path);
    if (!why.empty()) throw CacheError(why);
    const cv::Mat img = cv::imread(im.path, cv::IMREAD_COLOR);
    if (img.empty()) throw CacheError("cannot decode image");
    Letterbox lb;
    const cv::Mat canvas = letterbox_square(resize_long_side(img, S, linear), S, lb);
    return reshape(image_to_tensor(canvas), {3, S, S});  // RGB / 255, as the loader (data/image.h)
  };
}

namespace {

// The most entries of entry_bytes a shard file of at most kMaxShardBytes holds.
uint64_t max_shard_images(uint64_t entry_bytes) {
  uint64_t n = kMaxShardBytes / entry_bytes;
  while (n > 0 && data_offset_for(n) + n * entry_bytes > kMaxShardBytes) --n;
  return n;
}

}  // namespace

void check_cache_config(const CacheConfig& cfg) {
  const int64_t patch = cfg.oracle.patch;
  const std::string imgsz = "imgsz " + std::to_string(cfg.imgsz);
  if (patch <= 0 || cfg.oracle.channels <= 0)
    throw CacheError("oracle cache: oracle " + cfg.oracle.name + " has no patch size or channel count");
  if (cfg.imgsz <= 0 || cfg.imgsz % patch != 0)
    throw CacheError("oracle cache: " + imgsz + " is not a positive multiple of " + std::to_string(patch) +
                     " (the patch size of " + cfg.oracle.name + ")");
  if (cfg.imgsz > kMaxCacheImgsz)
    throw CacheError("oracle cache: " + imgsz + " is larger than " + std::to_string(kMaxCacheImgsz) +
                     " (the largest canvas a cache is made at; training runs at 672)");
  // What the reader accepts (oracle_cache_bounds.cpp): never write a cache it would refuse.
  if (cfg.oracle.channels > kMaxCacheChannels || cfg.imgsz / patch > kMaxCacheGrid)
    throw CacheError("oracle cache: oracle " + cfg.oracle.name + " gives " + std::to_string(cfg.oracle.channels) +
                     " channels on a " + std::to_string(cfg.imgsz / patch) + "-cell grid at " + imgsz +
                     "; a cache holds at most " + std::to_string(kMaxCacheChannels) + " channels and " +
                     std::to_string(kMaxCacheGrid) + " cells per side");
  if (cfg.resize != "linear" && cfg.resize != "eval")
    throw CacheError("oracle cache: resize must be 'linear' or 'eval', got '" + cfg.resize + "'");
  const std::string shard = "shard size " + std::to_string(cfg.shard_size);
  if (cfg.shard_size <= 0 || cfg.shard_size > kMaxCacheShardSize)
    throw CacheError("oracle cache: " + shard + " must be in 1.." + std::to_string(kMaxCacheShardSize));
  const int64_t grid = cfg.imgsz / patch;
  const uint64_t entry_bytes = uint64_t{2} * static_cast<uint64_t>(cfg.oracle.channels * grid * grid);
  const uint64_t n = static_cast<uint64_t>(cfg.shard_size);
  if (n > max_shard_images(entry_bytes)) {
    char gib[32];
    std::snprintf(gib, sizeof gib, "%.1f", (static_cast<double>(n) * static_cast<double>(entry_bytes)) / (1 << 30));
    throw CacheError("oracle cache: " + shard + " at " + imgsz + " makes shard files of " + gib + " GiB (" +
                     std::to_string(entry_bytes) + " bytes per image); the limit is " +
                     std::to_string(kMaxShardBytes >> 30) + " GiB, at most " +
                     std::to_string(max_shard_images(entry_bytes)) + " images per shard");
  }
}

}  // namespace auxft::oracle
