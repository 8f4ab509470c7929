// Writing and resuming the oracle cache (see oracle/oracle_cache.h,
// docs/oracle_cache.md).
//
// Run order: lock the folder, drop temp files of killed runs, decide for
// every shard what of the file on disk can be kept (its header must match the
// plan: same configuration fingerprint, position and per-image stamps; then
// each entry whose checksum verifies is kept), then compute the rest in
// order, each shard as temp file -> fsync -> rename -> manifest rewrite.
// Images are loaded one batch ahead on a helper thread. A failure of the
// image (undecodable) is recorded as a failed entry; a failure of the machine
// (out of memory, too many open files) stops the run and records nothing.
#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <future>
#include <memory>
#include <map>
#include <sstream>
#include <system_error>
#include <thread>

#include "oracle/float16.h"
#include "core/ops/ops.h"
#include "data/image.h"
#include "data/image_check.h"
#include "oracle/oracle_cache_format.h"
#include "oracle/oracle_cache_ranks.h"
#include "util/atomic_file.h"
#include "util/progress.h"
#include "data/transforms.h"
#include "data/yolo_dataset.h"

namespace auxft::oracle {

using nlohmann::json;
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
                                          std::string* root_out) {
  const DataYaml yaml = DataYaml::load(data_yaml);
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
  if (cfg.resize != "linear" && cfg.resize != "eval")
    throw CacheError("oracle cache: resize must be 'linear' or 'eval', got '" + cfg.resize + "'");
  const std::string shard = "shard size " + std::to_string(cfg.shard_size);
  if (cfg.shard_size <= 0) throw CacheError("oracle cache: " + shard + " must be positive");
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

namespace {

// Holds an exclusive flock on CACHE/.lock for the writer's lifetime.
class DirLock {
 public:
  explicit DirLock(const std::string& dir) {
    const std::string path = dir + "/.lock";
    fd_ = ::open(path.c_str(), O_CREAT | O_RDWR, 0644);
    if (fd_ < 0) throw CacheError("oracle cache: cannot create " + path + ": " + std::strerror(errno));
    if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
      ::close(fd_);
      throw CacheError("oracle cache " + dir + " is being written by another cache-oracle run");
    }
  }
  ~DirLock() { ::close(fd_); }  // releases the lock
  DirLock(const DirLock&) = delete;
  DirLock& operator=(const DirLock&) = delete;

 private:
  int fd_ = -1;
};

struct Plan {
  std::string dir;
  json config;
  std::string fp_hex;
  uint8_t fp[8];
  int64_t S = 0, C = 0, gh = 0, gw = 0, shard_size = 0, shards = 0;
  uint64_t entry_bytes = 0;
  int64_t shard_count(int64_t k, int64_t n) const { return std::min(shard_size, n - k * shard_size); }
};

// Closes a file descriptor when it goes out of scope.
struct FdCloser {
  int fd = -1;
  ~FdCloser() {
    if (fd >= 0) ::close(fd);
  }
};

// Reads exactly len bytes at off; false on a short read or an error.
bool pread_all(int fd, void* data, uint64_t len, uint64_t off) {
  auto* c = static_cast<char*>(data);
  while (len > 0) {
    const ssize_t r = ::pread(fd, c, len, static_cast<off_t>(off));
    if (r < 0 && errno == EINTR) continue;
    if (r <= 0) return false;
    c += r, off += static_cast<uint64_t>(r), len -= static_cast<uint64_t>(r);
  }
  return true;
}

// What of shard k on disk can be kept.
struct ShardCheck {
  bool usable = false;     // header and every slot's stamp match the plan
  ShardHeader header;
  std::vector<bool> keep;  // per slot: checksum verified (a failed entry: and its reason known)
  int64_t corrupt = 0;     // slots whose checksum failed
  int64_t kept() const { return usable ? std::count(keep.begin(), keep.end(), true) : 0; }
  bool all_kept() const { return usable && kept() == static_cast<int64_t>(keep.size()); }
};

// Checks shard k against the plan and verifies every entry's checksum (a
// full read of the file: what a rerun costs). Throws CacheError when the
// path is something other than a regular file.
ShardCheck check_shard(const Plan& p, int64_t k, const std::vector<CacheImage>& images,
                       const std::map<std::string, std::string>& old_errors) {
  ShardCheck c;
  const std::string path = p.dir + "/" + shard_name(k);
  std::error_code ec;
  if (!fs::exists(path, ec)) return c;
  FdCloser f{open_regular_file(path)};
  struct stat st;
  if (::fstat(f.fd, &st) != 0) return c;
  const uint64_t file_size = static_cast<uint64_t>(st.st_size);
  const int64_t n = p.shard_count(k, static_cast<int64_t>(images.size()));
  std::string head(data_offset_for(static_cast<uint64_t>(n)), '\0');
  if (!pread_all(f.fd, head.data(), head.size(), 0)) return c;
  ShardHeader& h = c.header;
  if (!decode_header(reinterpret_cast<const uint8_t*>(head.data()), head.size(), file_size, h).empty()) return c;
  if (std::memcmp(h.fingerprint, p.fp, 8) != 0 || h.first != static_cast<uint64_t>(k * p.shard_size) ||
      h.count != static_cast<uint64_t>(n) || h.C != p.C || h.h != p.gh || h.w != p.gw ||
      file_size != h.data_offset + h.entry_bytes * h.count)
    return c;
  for (int64_t j = 0; j < n; ++j)
    if (h.records[j].stamp != stamp_of(images[static_cast<size_t>(k * p.shard_size + j)])) return c;
  c.usable = true;
  c.keep.assign(static_cast<size_t>(n), false);
  std::string entry(h.entry_bytes, '\0');
  for (int64_t j = 0; j < n; ++j) {
    const CacheImage& im = images[static_cast<size_t>(k * p.shard_size + j)];
    const bool intact = pread_all(f.fd, entry.data(), h.entry_bytes, h.data_offset + h.entry_bytes * j) &&
                        fnv1a64(entry.data(), h.entry_bytes) == h.records[j].checksum;
    if (!intact) {
      ++c.corrupt;
      std::fprintf(stderr, "%swarning: %s entry %lld (key '%s'): checksum mismatch, recomputing it\n",
                   cache_ranks::rank_prefix(dist::world()).c_str(), path.c_str(), static_cast<long long>(j),
                   im.key.c_str());
    }
    // A failed entry's reason lives in the manifest; without it, redo the entry.
    c.keep[static_cast<size_t>(j)] = intact && (h.records[j].status == 0 || old_errors.count(im.key));
  }
  return c;
}

json build_manifest(const Plan& p, const CacheWriteOptions& opt, const std::vector<CacheImage>& images,
                    const std::map<std::string, std::string>& errors, const std::vector<bool>& complete) {
  json m;
  m["format"] = kFormatName;
  m["version"] = kVersion;
  m["config"] = p.config;
  m["fingerprint"] = p.fp_hex;
  m["data"] = {{"yaml", opt.data_yaml}, {"root", opt.data_root}, {"splits", opt.splits}};
  json entries = json::array();
  for (const auto& im : images) {
    json e = {{"key", im.key}, {"size", im.size}, {"mtime_ns", im.mtime_ns}, {"splits", im.splits}};
    if (auto it = errors.find(im.key); it != errors.end()) e["error"] = it->second;
    entries.push_back(std::move(e));
  }
  m["entries"] = std::move(entries);
  json shards = json::array();
  bool all = true;
  for (int64_t k = 0; k < p.shards; ++k) {
    shards.push_back({{"file", shard_name(k)},
                      {"first", k * p.shard_size},
                      {"count", p.shard_count(k, static_cast<int64_t>(images.size()))},
                      {"complete", static_cast<bool>(complete[k])}});
    all = all && complete[k];
  }
  m["shards"] = std::move(shards);
  m["complete"] = all;
  return m;
}

void write_manifest(const Plan& p, const json& m) { write_durable(p.dir + "/" + kManifest, m.dump(1) + "\n"); }

struct Loaded {
  Tensor image;       // (3, S, S) or undefined
  std::string error;  // why not (a fault of the image: recorded as a failed entry)
};
struct LoadedBatch {
  std::vector<Loaded> items;
  std::string stop;  // a fault of the machine (memory, file descriptors): the run stops
};

// Whether a loader exception is about the machine rather than the image, so
// that the image must not be recorded as unreadable.
bool is_transient(const std::exception& e) {
  if (dynamic_cast<const std::bad_alloc*>(&e)) return true;
  if (dynamic_cast<const std::system_error*>(&e)) return true;  // EMFILE, ENOMEM, filesystem and stream errors
  if (const auto* cv_err = dynamic_cast<const cv::Exception*>(&e)) return cv_err->code == cv::Error::StsNoMem;
  return false;
}

std::string describe_transient(const std::exception& e) {
  if (dynamic_cast<const std::bad_alloc*>(&e)) return std::string("out of memory (") + e.what() + ")";
  if (dynamic_cast<const cv::Exception*>(&e)) return std::string("out of memory (OpenCV: ") + e.what() + ")";
  return e.what();
}

// Loads images[idx[from]] .. images[idx[to - 1]].
LoadedBatch load_batch(const CacheImageLoader& load, const std::vector<CacheImage>& images,
                       const std::vector<int64_t>& idx, size_t from, size_t to, int64_t S) {
  LoadedBatch out;
  out.items.resize(to - from);
  for (size_t i = from; i < to; ++i) {
    Loaded& l = out.items[i - from];
    const CacheImage& im = images[static_cast<size_t>(idx[i])];
    try {
      l.image = load(im);
      if (l.image.shape() != Shape{3, S, S} || l.image.dtype() != DType::f32)
        l.error = "loader returned " + shape_str(l.image.shape()) + ", expected [3, " + std::to_string(S) + ", " +
                  std::to_string(S) + "] float32";
    } catch (const std::exception& e) {
      if (is_transient(e)) {
        out.stop = im.path + ": " + describe_transient(e) + " while loading it";
        return out;
      }
      l.error = e.what();
    }
    if (!l.error.empty()) l.image = Tensor();
  }
  return out;
}

// The temp file of a shard being written; removed unless committed.
struct TempShard {
  std::string path;
  int fd = -1;
  bool committed = false;
  ~TempShard() {
    if (fd >= 0) ::close(fd);
    if (!committed) ::unlink(path.c_str());
  }
};

std::string key_list(const std::vector<CacheImage>& images, const std::vector<int64_t>& idx) {
  std::string out;
  for (int64_t i : idx) out += (out.empty() ? "" : ", ") + images[static_cast<size_t>(i)].key;
  return out;
}

// Writes shard k into a temp file and renames it into place: the entries
// `old` keeps are copied from the file on disk, the others computed.
void compute_shard(const Plan& p, int64_t k, const std::vector<CacheImage>& images, Oracle& oracle,
                   const CacheWriteOptions& opt, const CacheImageLoader& load, Progress* bar, CacheWriteReport& rep,
                   std::map<std::string, std::string>& errors, const ShardCheck& old) {
  const int64_t first = k * p.shard_size, n = p.shard_count(k, static_cast<int64_t>(images.size()));
  ShardHeader h;
  h.C = static_cast<uint32_t>(p.C), h.h = static_cast<uint32_t>(p.gh), h.w = static_cast<uint32_t>(p.gw);
  h.count = static_cast<uint32_t>(n);
  h.first = static_cast<uint64_t>(first);
  h.entry_bytes = p.entry_bytes;
  h.data_offset = data_offset_for(h.count);
  std::memcpy(h.fingerprint, p.fp, 8);
  h.records.resize(static_cast<size_t>(n));

  const std::string path = p.dir + "/" + shard_name(k);
  TempShard tmp;
  tmp.path = path + ".tmp." + std::to_string(::getpid());
  tmp.fd = ::open(tmp.path.c_str(), O_CREAT | O_TRUNC | O_WRONLY | O_CLOEXEC, 0644);
  if (tmp.fd < 0) throw CacheError("oracle cache: cannot create " + tmp.path + ": " + std::strerror(errno));
  auto pwrite_all = [&](const void* data, uint64_t len, uint64_t off) {
    const auto* c = static_cast<const char*>(data);
    while (len > 0) {
      const ssize_t w = ::pwrite(tmp.fd, c, len, static_cast<off_t>(off));
      if (w < 0 && errno == EINTR) continue;
      if (w <= 0)
        throw CacheError("oracle cache: write to " + tmp.path + " failed (disk full?): " + std::strerror(errno));
      c += w, off += static_cast<uint64_t>(w), len -= static_cast<uint64_t>(w);
    }
  };
  if (::ftruncate(tmp.fd, static_cast<off_t>(h.data_offset + h.entry_bytes * h.count)) != 0)
    throw CacheError("oracle cache: cannot size " + tmp.path + ": " + std::strerror(errno));

  // The verified entries of the file on disk, copied as they are.
  std::vector<int64_t> todo;  // global indices to compute
  if (old.kept() > 0) {
    FdCloser src{open_regular_file(path)};
    std::string entry(p.entry_bytes, '\0');
    for (int64_t slot = 0; slot < n; ++slot) {
      if (!old.keep[static_cast<size_t>(slot)]) continue;
      const uint64_t off = h.data_offset + p.entry_bytes * static_cast<uint64_t>(slot);
      if (!pread_all(src.fd, entry.data(), p.entry_bytes, off) ||
          fnv1a64(entry.data(), p.entry_bytes) != old.header.records[static_cast<size_t>(slot)].checksum)
        throw CacheError("oracle cache: " + path + " changed while it was being repaired; run cache-oracle again");
      pwrite_all(entry.data(), p.entry_bytes, off);
      h.records[static_cast<size_t>(slot)] = old.header.records[static_cast<size_t>(slot)];
    }
  }
  for (int64_t slot = 0; slot < n; ++slot)
    if (!(old.usable && old.keep[static_cast<size_t>(slot)])) todo.push_back(first + slot);

  const std::vector<uint16_t> zeros(p.entry_bytes / 2, 0);
  std::vector<uint16_t> half(p.entry_bytes / 2);
  const size_t B = static_cast<size_t>(opt.batch), T = todo.size();
  const int64_t per = p.C * p.gh * p.gw;
  std::future<LoadedBatch> next;
  if (T > 0)
    next = std::async(std::launch::async, load_batch, std::cref(load), std::cref(images), std::cref(todo), size_t{0},
                      std::min(B, T), p.S);
  for (size_t b0 = 0; b0 < T; b0 += B) {
    const size_t b1 = std::min(b0 + B, T);
    LoadedBatch batch = next.get();
    if (!batch.stop.empty())
      throw CacheError("oracle cache " + p.dir + ": " + batch.stop +
                       "; that is not a fault of the image, so nothing was recorded for it: free memory or other "
                       "resources (or lower --imgsz / --batch) and run cache-oracle again to retry");
    if (b1 < T)
      next = std::async(std::launch::async, load_batch, std::cref(load), std::cref(images), std::cref(todo), b1,
                        std::min(b1 + B, T), p.S);
    std::vector<int64_t> ok;  // global indices of the loaded images
    for (size_t t = b0; t < b1; ++t)
      if (batch.items[t - b0].image.defined()) ok.push_back(todo[t]);
    Tensor feats;
    if (!ok.empty()) {
      try {
        Tensor x = Tensor::empty({static_cast<int64_t>(ok.size()), 3, p.S, p.S});
        size_t j = 0;
        for (size_t t = b0; t < b1; ++t)
          if (batch.items[t - b0].image.defined())
            std::memcpy(x.data<float>() + j++ * 3 * p.S * p.S, batch.items[t - b0].image.data<float>(),
                        sizeof(float) * 3 * p.S * p.S);
        feats = oracle.compute(x);
      } catch (const std::bad_alloc&) {
        throw CacheError("oracle cache " + p.dir + ": the oracle " + oracle.info().name + " ran out of memory on " +
                         std::to_string(ok.size()) + " images at imgsz " + std::to_string(p.S) + " (" +
                         key_list(images, ok) + "); nothing was recorded for them: lower --batch (or --imgsz) and "
                         "run cache-oracle again");
      }
      const Shape want{static_cast<int64_t>(ok.size()), p.C, p.gh, p.gw};
      if (feats.shape() != want || feats.dtype() != DType::f32 || !feats.is_contiguous())
        throw CacheError("oracle " + oracle.info().name + " returned " + shape_str(feats.shape()) + ", expected " +
                         shape_str(want));
    }
    size_t j = 0;
    for (size_t t = b0; t < b1; ++t) {
      const int64_t i = todo[t], slot = i - first;
      const CacheImage& im = images[static_cast<size_t>(i)];
      Record& r = h.records[static_cast<size_t>(slot)];
      const Loaded& l = batch.items[t - b0];
      if (!l.image.defined()) {
        r.status = 1;
        r.checksum = fnv1a64(zeros.data(), p.entry_bytes);
        errors[im.key] = l.error;
        ++rep.failed;
        std::fprintf(stderr, "%swarning: %s: %s (no oracle features cached)\n",
                     cache_ranks::rank_prefix(dist::world()).c_str(), im.path.c_str(), l.error.c_str());
      } else {
        const float* f = feats.data<float>() + static_cast<int64_t>(j++) * per;
        for (int64_t e = 0; e < per; ++e) {
          half[static_cast<size_t>(e)] = float_to_half(f[e]);
          rep.overflowed += (half[static_cast<size_t>(e)] & 0x7FFFu) == 0x7C00u;
        }
        r.status = 0;
        r.checksum = fnv1a64(half.data(), p.entry_bytes);
        pwrite_all(half.data(), p.entry_bytes, h.data_offset + p.entry_bytes * static_cast<uint64_t>(slot));
        errors.erase(im.key);
      }
      r.stamp = stamp_of(im);
      ++rep.computed;
      if (bar) bar->advance();
      if (opt.after_image) opt.after_image(rep.computed);
    }
  }
  const std::string head = encode_header(h);
  pwrite_all(head.data(), head.size(), 0);
  if (::fsync(tmp.fd) != 0) throw CacheError("oracle cache: fsync of " + tmp.path + " failed: " + std::strerror(errno));
  ::close(tmp.fd);
  tmp.fd = -1;
  try {
    util::commit_file(tmp.path, path);  // the rename, with the kill-test fault hook (util/atomic_file.h)
  } catch (const std::exception& e) {
    throw CacheError(std::string("oracle cache: ") + e.what());
  }
  tmp.committed = true;
  fsync_dir(p.dir);
}

// The parts of an earlier run's manifest the writer uses.
struct OldManifest {
  bool present = false;  // a manifest of this format that could be read
  std::string fingerprint;
  json config;
  std::map<std::string, std::string> errors;  // key -> why the image could not be read
};

// Reads the manifest an earlier run left. One that cannot be used (malformed
// JSON, fields of the wrong type) is treated as lost, with a warning: the
// shards are then verified one by one. Throws CacheError when the path is
// not a regular file.
OldManifest read_old_manifest(const std::string& path) {
  OldManifest old;
  if (!fs::exists(path)) return old;
  const std::string text = read_regular_file(path);
  try {
    const json j = json::parse(text);
    if (!j.is_object() || j.value("format", "") != kFormatName) return old;
    old.fingerprint = j.at("fingerprint").get<std::string>();
    old.config = j.value("config", json::object());
    for (const auto& e : j.value("entries", json::array()))
      if (e.contains("error")) old.errors[e.at("key").get<std::string>()] = e.at("error").get<std::string>();
    old.present = true;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "warning: %s cannot be used (%s); verifying the shards one by one\n", path.c_str(), e.what());
    return OldManifest{};
  }
  return old;
}

// Leftovers of killed runs and shards beyond the plan.
void clean_dir(const Plan& p) {
  for (const auto& e : fs::directory_iterator(p.dir)) {
    const std::string name = e.path().filename().string();
    const bool temp = name.find(".tmp.") != std::string::npos;
    bool extra = false;
    if (name.size() == 15 && name.rfind("shard-", 0) == 0 && name.substr(11) == ".bin") {
      try {
        extra = std::stoll(name.substr(6, 5)) >= p.shards;
      } catch (const std::exception&) {
      }
    }
    if (temp || extra) fs::remove(e.path());
  }
}

}  // namespace

namespace {

// Rank 0's preparation of the folder: the earlier run's manifest (a cache of
// another configuration is refused, or removed with --overwrite), then the
// leftovers of killed runs.
OldManifest prepare_folder(const Plan& p, const CacheWriteOptions& opt) {
  const std::string manifest_path = p.dir + "/" + kManifest;
  OldManifest old;
  try {
    old = read_old_manifest(manifest_path);
  } catch (const CacheError& e) {
    throw CacheError("oracle cache " + p.dir + ": " + e.what());
  }
  if (old.present && old.fingerprint != p.fp_hex) {
    if (!opt.overwrite) {
      std::string diff;
      for (const auto& op : json::diff(old.config, p.config)) {
        diff += (diff.empty() ? "" : "; ") + op.value("path", std::string()) + " -> " + op.value("value", json()).dump();
      }
      throw CacheError("oracle cache " + p.dir + " was made with another configuration (" + diff +
                       "); choose another --out, or --overwrite to replace it");
    }
    for (const auto& e : fs::directory_iterator(p.dir))
      if (e.path().filename().string().rfind("shard-", 0) == 0) fs::remove(e.path());
    fs::remove(manifest_path);
    old = OldManifest{};
  }
  clean_dir(p);
  return old;
}

// The reasons of the earlier run's failed entries, read by rank 0, for every
// rank. The other ranks wait here until rank 0 has cleaned the folder.
std::map<std::string, std::string> broadcast_errors(const dist::ProcessGroup& g,
                                                    const std::map<std::string, std::string>& errors) {
  if (g.size() == 1) return errors;
  std::string s = g.is_main() ? json(errors).dump() : std::string();
  g.broadcast(s);
  return json::parse(s).get<std::map<std::string, std::string>>();
}

// Checks this rank's shards against the plan (a full read of each): what can
// be kept, and the kept failed entries with their reasons.
cache_ranks::RankTally check_own_shards(const Plan& p, const std::vector<CacheImage>& images,
                                        const std::map<std::string, std::string>& old_errors,
                                        std::vector<ShardCheck>& checks, const dist::ProcessGroup& g) {
  cache_ranks::RankTally t;
  for (int64_t k = 0; k < p.shards; ++k) {
    if (!cache_ranks::owns_shard(g, k)) continue;
    ShardCheck& c = checks[static_cast<size_t>(k)];
    try {
      c = check_shard(p, k, images, old_errors);
    } catch (const CacheError& e) {
      throw CacheError("oracle cache " + p.dir + ": " + e.what());
    }
    t.counts.corrupt += c.corrupt;
    if (c.all_kept()) {
      t.complete.push_back(k);
      ++t.counts.shards_reused;
    }
    const int64_t n = p.shard_count(k, static_cast<int64_t>(images.size()));
    t.counts.reused += c.kept();
    t.todo += n - c.kept();
    // Kept failed entries keep their reasons (check_shard keeps only those that have one).
    for (int64_t j = 0; j < n && c.usable; ++j) {
      const std::string& key = images[static_cast<size_t>(k * p.shard_size + j)].key;
      const auto reason = old_errors.find(key);
      if (c.keep[static_cast<size_t>(j)] && c.header.records[static_cast<size_t>(j)].status != 0 &&
          reason != old_errors.end()) {
        t.errors[key] = reason->second;
        ++t.counts.failed;
      }
    }
  }
  return t;
}

// The failed entries of this rank's shards.
std::map<std::string, std::string> own_errors(const Plan& p, const std::vector<CacheImage>& images,
                                              const std::map<std::string, std::string>& errors,
                                              const dist::ProcessGroup& g) {
  std::map<std::string, std::string> out;
  for (int64_t k = 0; k < p.shards; ++k) {
    if (!cache_ranks::owns_shard(g, k)) continue;
    for (int64_t j = 0; j < p.shard_count(k, static_cast<int64_t>(images.size())); ++j) {
      const std::string& key = images[static_cast<size_t>(k * p.shard_size + j)].key;
      if (auto it = errors.find(key); it != errors.end()) out[key] = it->second;
    }
  }
  return out;
}

// Rank 0, before the final manifest of a job of several ranks: every shard
// must be there, at its planned size, else the other ranks wrote into a
// folder rank 0 does not see (no shared filesystem). Retried for a few
// seconds, as a network filesystem may show another host's rename late.
void check_shards_visible(const Plan& p, int64_t n_images, int ranks) {
  for (int64_t k = 0; k < p.shards; ++k) {
    const std::string path = p.dir + "/" + shard_name(k);
    const uint64_t n = static_cast<uint64_t>(p.shard_count(k, n_images));
    const uint64_t want = data_offset_for(n) + p.entry_bytes * n;
    for (int attempt = 0;; ++attempt) {
      struct stat st;
      if (::stat(path.c_str(), &st) == 0 && S_ISREG(st.st_mode) && static_cast<uint64_t>(st.st_size) == want) break;
      if (attempt == 20)
        throw CacheError("oracle cache " + p.dir + ": " + shard_name(k) + ", written by rank " +
                         std::to_string(k % ranks) + ", is missing or incomplete for rank 0: the cache folder must be "
                         "on a filesystem every rank shares (docs/distributed.md)");
      std::this_thread::sleep_for(std::chrono::milliseconds(250));
    }
  }
}

}  // namespace

CacheWriteReport write_oracle_cache(const std::string& dir, const CacheConfig& cfg,
                                    const std::vector<CacheImage>& images, Oracle& oracle,
                                    const CacheWriteOptions& opt) {
  const auto t0 = std::chrono::steady_clock::now();
  const OracleInfo& info = oracle.info();
  if (info.name != cfg.oracle.name || info.weights_hash != cfg.oracle.weights_hash)
    throw CacheError("oracle cache: the configuration names oracle " + cfg.oracle.name + " but got " + info.name);
  CacheConfig checked = cfg;
  checked.oracle.patch = info.patch, checked.oracle.channels = info.channels;
  check_cache_config(checked);
  if (opt.batch < 1) throw CacheError("oracle cache: batch " + std::to_string(opt.batch) + " must be at least 1");
  for (size_t i = 1; i < images.size(); ++i)
    if (!(images[i - 1].key < images[i].key))
      throw CacheError("oracle cache: image keys must be unique and sorted (" + images[i - 1].key + ", " +
                       images[i].key + ")");

  const dist::ProcessGroup& g = dist::world();
  Plan p;
  p.dir = dir;
  p.S = cfg.imgsz, p.C = info.channels, p.gh = cfg.imgsz / info.patch, p.gw = p.gh;
  p.shard_size = cfg.shard_size;
  p.shards = (static_cast<int64_t>(images.size()) + p.shard_size - 1) / p.shard_size;
  p.entry_bytes = static_cast<uint64_t>(2 * p.C * p.gh * p.gw);
  p.config = config_to_json(cfg, p.gh, p.gw);
  p.fp_hex = fingerprint_hex(p.config);
  fingerprint_bytes(p.fp_hex, p.fp);
  cache_ranks::check_same_plan(g, cache_ranks::plan_text(dir, p.fp_hex, opt, images));

  // Rank 0 alone locks the folder, reads what an earlier run left and cleans it.
  std::unique_ptr<DirLock> lock;
  OldManifest old;
  if (g.is_main()) {
    fs::create_directories(dir);
    lock = std::make_unique<DirLock>(dir);
    old = prepare_folder(p, opt);
  }
  const std::map<std::string, std::string> old_errors = broadcast_errors(g, old.errors);

  // Each rank checks its own shards (shard k: rank k % N); rank 0 records the
  // job-wide state before any shard is rewritten.
  std::vector<ShardCheck> checks(static_cast<size_t>(p.shards));
  cache_ranks::RankTally mine = check_own_shards(p, images, old_errors, checks, g);
  const cache_ranks::RankTally start = cache_ranks::merge(g, mine);
  std::vector<bool> complete(static_cast<size_t>(p.shards), false);
  for (int64_t k : start.complete) complete[static_cast<size_t>(k)] = true;
  std::map<std::string, std::string> errors = start.errors;
  if (g.is_main()) write_manifest(p, build_manifest(p, opt, images, errors, complete));
  g.barrier();

  CacheWriteReport rep = mine.counts;
  rep.images = static_cast<int64_t>(images.size());
  rep.shards = p.shards;
  if (g.size() > 1 && g.is_main() && opt.progress && start.todo > 0)
    std::fprintf(stderr, "cache-oracle: %d ranks, %lld images to compute, %lld of them on rank 0 (the bar shows "
                 "rank 0's share)\n", g.size(), static_cast<long long>(start.todo),
                 static_cast<long long>(mine.todo));
  if (mine.todo > 0) {
    const CacheImageLoader load = opt.load ? opt.load : default_cache_loader(cfg);
    std::unique_ptr<Progress> bar;
    if (opt.progress && g.is_main())
      bar = std::make_unique<Progress>("cache-oracle " + info.name + (g.size() > 1 ? " (rank 0)" : ""), mine.todo);
    for (int64_t k = 0; k < p.shards; ++k) {
      if (complete[k] || !cache_ranks::owns_shard(g, k)) continue;
      compute_shard(p, k, images, oracle, opt, load, bar.get(), rep, errors, checks[static_cast<size_t>(k)]);
      complete[k] = true;
      ++rep.shards_written;
      if (g.is_main()) write_manifest(p, build_manifest(p, opt, images, errors, complete));
    }
    if (bar) bar->finish();
  }
  if (g.size() > 1) {
    // The job's result: every rank's counts and failed entries, then rank 0's final manifest.
    mine.counts = rep;
    mine.errors = own_errors(p, images, errors, g);
    const cache_ranks::RankTally all = cache_ranks::merge(g, mine);
    errors = all.errors;
    rep = all.counts;
    rep.images = static_cast<int64_t>(images.size());
    rep.shards = p.shards;
    if (g.is_main() && start.todo > 0) {
      check_shards_visible(p, rep.images, g.size());
      complete.assign(complete.size(), true);
      write_manifest(p, build_manifest(p, opt, images, errors, complete));
    }
  }
  rep.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (rep.images > 0 && rep.failed == rep.images && g.is_main()) {
    const auto& [key, why] = *errors.begin();
    throw CacheError("oracle cache " + dir + ": all " + std::to_string(rep.images) + " images failed (the first, " +
                     key + ": " + why + "); no features are cached: check the dataset's images");
  }
  return rep;
}

}  // namespace auxft::oracle
