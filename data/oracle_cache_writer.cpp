// Writing and resuming the oracle cache (see data/oracle_cache.h,
// docs/oracle_cache.md).
//
// Run order: lock the folder, drop temp files of killed runs, decide for
// every shard whether the file on disk can be kept (header matches the plan:
// same configuration fingerprint, position and per-image stamps; either the
// manifest says it is complete or its checksums verify), then compute the
// others in order, each as temp file -> fsync -> rename -> manifest rewrite.
// Images are loaded one batch ahead on a helper thread.
#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <fstream>
#include <future>
#include <memory>
#include <map>
#include <sstream>

#include "data/float16.h"
#include "core/ops/ops.h"
#include "data/image.h"
#include "data/image_check.h"
#include "data/oracle_cache_format.h"
#include "data/progress.h"
#include "data/transforms.h"
#include "data/yolo_dataset.h"

namespace auxft::data {

using nlohmann::json;
using namespace cache_format;

std::string CacheWriteReport::summary() const {
  std::ostringstream os;
  os << images << " images in " << shards << " shards: " << computed << " computed, " << reused << " kept from an "
     << "earlier run, " << failed << " failed; " << shards_written << " shards written, " << shards_reused << " kept";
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

// Up to n bytes from the start of a file (fewer if it is shorter).
std::string read_prefix(const std::string& path, uint64_t n) {
  std::ifstream in(path, std::ios::binary);
  std::string out(n, '\0');
  in.read(out.data(), static_cast<std::streamsize>(n));
  out.resize(static_cast<size_t>(std::max<std::streamsize>(0, in.gcount())));
  return out;
}

// Whether shard k on disk holds exactly the planned entries. Reads the
// header only, plus the payload when the old manifest does not vouch for it.
bool shard_reusable(const Plan& p, int64_t k, const std::vector<CacheImage>& images, bool manifest_complete,
                    const std::map<std::string, std::string>& old_errors) {
  const std::string path = p.dir + "/" + shard_name(k);
  std::error_code ec;
  const uint64_t file_size = fs::file_size(path, ec);
  if (ec) return false;
  const int64_t n = p.shard_count(k, static_cast<int64_t>(images.size()));
  const std::string head = read_prefix(path, data_offset_for(static_cast<uint64_t>(n)));
  if (head.size() != data_offset_for(static_cast<uint64_t>(n))) return false;
  ShardHeader h;
  if (!decode_header(reinterpret_cast<const uint8_t*>(head.data()), head.size(), file_size, h).empty()) return false;
  if (std::memcmp(h.fingerprint, p.fp, 8) != 0 || h.first != static_cast<uint64_t>(k * p.shard_size) ||
      h.count != static_cast<uint64_t>(n) || h.C != p.C || h.h != p.gh || h.w != p.gw ||
      file_size != h.data_offset + h.entry_bytes * h.count)
    return false;
  std::ifstream in;
  std::string entry;
  if (!manifest_complete) {
    in.open(path, std::ios::binary);
    entry.resize(h.entry_bytes);
  }
  for (int64_t j = 0; j < n; ++j) {
    const CacheImage& im = images[static_cast<size_t>(k * p.shard_size + j)];
    if (h.records[j].stamp != stamp_of(im)) return false;
    // A failed entry's reason lives in the manifest; without it, redo the shard.
    if (h.records[j].status != 0 && !(manifest_complete && old_errors.count(im.key))) return false;
    // A shard the old manifest does not vouch for (the run was killed between
    // its rename and the manifest update) must also pass its checksums.
    if (!manifest_complete) {
      in.seekg(static_cast<std::streamoff>(h.data_offset + h.entry_bytes * j));
      in.read(entry.data(), static_cast<std::streamsize>(h.entry_bytes));
      if (!in || fnv1a64(entry.data(), h.entry_bytes) != h.records[j].checksum) return false;
    }
  }
  return true;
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
  std::string error;  // why not
};

std::vector<Loaded> load_batch(const CacheImageLoader& load, const std::vector<CacheImage>& images, int64_t from,
                               int64_t to, int64_t S) {
  std::vector<Loaded> out(static_cast<size_t>(to - from));
  for (int64_t i = from; i < to; ++i) {
    Loaded& l = out[static_cast<size_t>(i - from)];
    try {
      l.image = load(images[static_cast<size_t>(i)]);
      if (l.image.shape() != Shape{3, S, S} || l.image.dtype() != DType::f32)
        l.error = "loader returned " + shape_str(l.image.shape()) + ", expected [3, " + std::to_string(S) + ", " +
                  std::to_string(S) + "] float32";
    } catch (const std::exception& e) {
      l.error = e.what();
    }
    if (!l.error.empty()) l.image = Tensor();
  }
  return out;
}

// Computes shard k into a temp file and renames it into place.
void compute_shard(const Plan& p, int64_t k, const std::vector<CacheImage>& images, nn::Oracle& oracle,
                   const CacheWriteOptions& opt, const CacheImageLoader& load, Progress* bar,
                   CacheWriteReport& rep, std::map<std::string, std::string>& errors) {
  const int64_t first = k * p.shard_size, n = p.shard_count(k, static_cast<int64_t>(images.size()));
  ShardHeader h;
  h.C = static_cast<uint32_t>(p.C), h.h = static_cast<uint32_t>(p.gh), h.w = static_cast<uint32_t>(p.gw);
  h.count = static_cast<uint32_t>(n);
  h.first = static_cast<uint64_t>(first);
  h.entry_bytes = p.entry_bytes;
  h.data_offset = data_offset_for(h.count);
  std::memcpy(h.fingerprint, p.fp, 8);
  h.records.resize(static_cast<size_t>(n));

  const std::string path = p.dir + "/" + shard_name(k), tmp = path + ".tmp." + std::to_string(::getpid());
  const int fd = ::open(tmp.c_str(), O_CREAT | O_TRUNC | O_WRONLY, 0644);
  if (fd < 0) throw CacheError("oracle cache: cannot create " + tmp + ": " + std::strerror(errno));
  struct Closer {
    int fd;
    ~Closer() {
      if (fd >= 0) ::close(fd);
    }
  } closer{fd};
  auto pwrite_all = [&](const void* data, uint64_t len, uint64_t off) {
    const auto* c = static_cast<const char*>(data);
    while (len > 0) {
      const ssize_t w = ::pwrite(fd, c, len, static_cast<off_t>(off));
      if (w < 0 && errno == EINTR) continue;
      if (w <= 0) throw CacheError("oracle cache: write to " + tmp + " failed (disk full?): " + std::strerror(errno));
      c += w, off += static_cast<uint64_t>(w), len -= static_cast<uint64_t>(w);
    }
  };
  if (::ftruncate(fd, static_cast<off_t>(h.data_offset + h.entry_bytes * h.count)) != 0)
    throw CacheError("oracle cache: cannot size " + tmp + ": " + std::strerror(errno));

  const std::vector<uint16_t> zeros(p.entry_bytes / 2, 0);
  std::vector<uint16_t> half(p.entry_bytes / 2);
  const int64_t B = std::max(1, opt.batch), per = p.C * p.gh * p.gw;
  std::future<std::vector<Loaded>> next =
      std::async(std::launch::async, load_batch, std::cref(load), std::cref(images), first, std::min(first + B, first + n), p.S);
  for (int64_t b0 = first; b0 < first + n; b0 += B) {
    const int64_t b1 = std::min(b0 + B, first + n);
    std::vector<Loaded> batch = next.get();
    if (b1 < first + n)
      next = std::async(std::launch::async, load_batch, std::cref(load), std::cref(images), b1,
                        std::min(b1 + B, first + n), p.S);
    std::vector<int64_t> ok;
    for (int64_t i = b0; i < b1; ++i)
      if (batch[static_cast<size_t>(i - b0)].image.defined()) ok.push_back(i);
    Tensor feats;
    if (!ok.empty()) {
      Tensor x = Tensor::empty({static_cast<int64_t>(ok.size()), 3, p.S, p.S});
      for (size_t j = 0; j < ok.size(); ++j)
        std::memcpy(x.data<float>() + j * 3 * p.S * p.S, batch[static_cast<size_t>(ok[j] - b0)].image.data<float>(),
                    sizeof(float) * 3 * p.S * p.S);
      feats = oracle.compute(x);
      const Shape want{static_cast<int64_t>(ok.size()), p.C, p.gh, p.gw};
      if (feats.shape() != want || feats.dtype() != DType::f32 || !feats.is_contiguous())
        throw CacheError("oracle " + oracle.info().name + " returned " + shape_str(feats.shape()) + ", expected " +
                         shape_str(want));
    }
    size_t j = 0;
    for (int64_t i = b0; i < b1; ++i) {
      const int64_t slot = i - first;
      Record& r = h.records[static_cast<size_t>(slot)];
      const Loaded& l = batch[static_cast<size_t>(i - b0)];
      if (!l.image.defined()) {
        r.status = 1;
        r.checksum = fnv1a64(zeros.data(), p.entry_bytes);
        errors[images[static_cast<size_t>(i)].key] = l.error;
        ++rep.failed;
        std::fprintf(stderr, "warning: %s: %s (no oracle features cached)\n", images[static_cast<size_t>(i)].path.c_str(),
                     l.error.c_str());
      } else {
        const float* f = feats.data<float>() + static_cast<int64_t>(j++) * per;
        for (int64_t e = 0; e < per; ++e) {
          half[static_cast<size_t>(e)] = float_to_half(f[e]);
          rep.overflowed += (half[static_cast<size_t>(e)] & 0x7FFFu) == 0x7C00u;
        }
        r.checksum = fnv1a64(half.data(), p.entry_bytes);
        pwrite_all(half.data(), p.entry_bytes, h.data_offset + p.entry_bytes * static_cast<uint64_t>(slot));
        errors.erase(images[static_cast<size_t>(i)].key);
      }
      r.stamp = stamp_of(images[static_cast<size_t>(i)]);
      ++rep.computed;
      if (bar) bar->advance();
      if (opt.after_image) opt.after_image(rep.computed);
    }
  }
  const std::string head = encode_header(h);
  pwrite_all(head.data(), head.size(), 0);
  if (::fsync(fd) != 0) throw CacheError("oracle cache: fsync of " + tmp + " failed: " + std::strerror(errno));
  ::close(fd);
  closer.fd = -1;
  if (::rename(tmp.c_str(), path.c_str()) != 0)
    throw CacheError("oracle cache: cannot rename " + tmp + " to " + path + ": " + std::strerror(errno));
  fsync_dir(p.dir);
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

CacheWriteReport write_oracle_cache(const std::string& dir, const CacheConfig& cfg,
                                    const std::vector<CacheImage>& images, nn::Oracle& oracle,
                                    const CacheWriteOptions& opt) {
  const auto t0 = std::chrono::steady_clock::now();
  const nn::OracleInfo& info = oracle.info();
  if (info.name != cfg.oracle.name || info.weights_hash != cfg.oracle.weights_hash)
    throw CacheError("oracle cache: the configuration names oracle " + cfg.oracle.name + " but got " + info.name);
  if (cfg.imgsz <= 0 || cfg.imgsz % info.patch != 0)
    throw CacheError("oracle cache: imgsz " + std::to_string(cfg.imgsz) + " is not a multiple of the patch size " +
                     std::to_string(info.patch));
  if (cfg.shard_size <= 0) throw CacheError("oracle cache: shard size must be positive");
  if (cfg.resize != "linear" && cfg.resize != "eval")
    throw CacheError("oracle cache: resize must be 'linear' or 'eval', got '" + cfg.resize + "'");
  for (size_t i = 1; i < images.size(); ++i)
    if (!(images[i - 1].key < images[i].key))
      throw CacheError("oracle cache: image keys must be unique and sorted (" + images[i - 1].key + ", " +
                       images[i].key + ")");

  fs::create_directories(dir);
  DirLock lock(dir);
  Plan p;
  p.dir = dir;
  p.S = cfg.imgsz, p.C = info.channels, p.gh = cfg.imgsz / info.patch, p.gw = p.gh;
  p.shard_size = cfg.shard_size;
  p.shards = (static_cast<int64_t>(images.size()) + p.shard_size - 1) / p.shard_size;
  p.entry_bytes = static_cast<uint64_t>(2 * p.C * p.gh * p.gw);
  p.config = config_to_json(cfg, p.gh, p.gw);
  p.fp_hex = fingerprint_hex(p.config);
  fingerprint_bytes(p.fp_hex, p.fp);

  // What an earlier run left.
  const std::string manifest_path = dir + "/" + kManifest;
  json old;
  bool have_old = false;
  if (fs::exists(manifest_path)) {
    try {
      old = json::parse(read_text_file(manifest_path));
      have_old = old.value("format", "") == kFormatName;
    } catch (const std::exception&) {
      have_old = false;  // unreadable: shards are still checked one by one
    }
  }
  if (have_old && old.value("fingerprint", "") != p.fp_hex) {
    if (!opt.overwrite) {
      std::string diff;
      for (const auto& op : json::diff(old.value("config", json::object()), p.config)) {
        diff += (diff.empty() ? "" : "; ") + op.value("path", std::string()) + " -> " + op.value("value", json()).dump();
      }
      throw CacheError("oracle cache " + dir + " was made with another configuration (" + diff +
                       "); choose another --out, or --overwrite to replace it");
    }
    for (const auto& e : fs::directory_iterator(dir))
      if (e.path().filename().string().rfind("shard-", 0) == 0) fs::remove(e.path());
    fs::remove(manifest_path);
    have_old = false;
  }
  clean_dir(p);
  std::map<std::string, std::string> old_errors;
  std::map<std::string, bool> old_complete;  // shard file -> complete in the old manifest
  if (have_old) {
    for (const auto& e : old.value("entries", json::array()))
      if (e.contains("error")) old_errors[e.at("key").get<std::string>()] = e.at("error").get<std::string>();
    for (const auto& s : old.value("shards", json::array()))
      old_complete[s.at("file").get<std::string>()] = s.value("complete", false);
  }

  CacheWriteReport rep;
  rep.images = static_cast<int64_t>(images.size());
  rep.shards = p.shards;
  std::vector<bool> complete(static_cast<size_t>(p.shards), false);
  std::map<std::string, std::string> errors;
  int64_t todo = 0;
  for (int64_t k = 0; k < p.shards; ++k) {
    const bool vouched = old_complete.count(shard_name(k)) && old_complete[shard_name(k)];
    complete[k] = shard_reusable(p, k, images, vouched, old_errors);
    const int64_t n = p.shard_count(k, rep.images);
    if (complete[k]) {
      ++rep.shards_reused;
      rep.reused += n;
      for (int64_t j = 0; j < n; ++j) {
        const std::string& key = images[static_cast<size_t>(k * p.shard_size + j)].key;
        if (auto it = old_errors.find(key); it != old_errors.end()) {
          errors[key] = it->second;
          ++rep.failed;
        }
      }
    } else {
      todo += n;
    }
  }
  write_manifest(p, build_manifest(p, opt, images, errors, complete));
  if (todo > 0) {
    const CacheImageLoader load = opt.load ? opt.load : default_cache_loader(cfg);
    std::unique_ptr<Progress> bar;
    if (opt.progress) bar = std::make_unique<Progress>("cache-oracle " + info.name, todo);
    for (int64_t k = 0; k < p.shards; ++k) {
      if (complete[k]) continue;
      compute_shard(p, k, images, oracle, opt, load, bar.get(), rep, errors);
      complete[k] = true;
      ++rep.shards_written;
      write_manifest(p, build_manifest(p, opt, images, errors, complete));
    }
    if (bar) bar->finish();
  }
  rep.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return rep;
}

}  // namespace auxft::data
