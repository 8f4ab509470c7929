// Reading the oracle cache: manifest, memory-mapped shards, staleness and
// checksum checks (see oracle/oracle_cache.h, docs/oracle_cache.md).
#include "oracle/oracle_cache.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cstdint>
#include <cerrno>
#include <cstring>
#include <unordered_map>

#include "core/ops/ops.h"
#include "core/float16.h"
#include "oracle/oracle_cache_format.h"
#include "util/printable.h"

namespace auxft::oracle {

using nlohmann::json;
using namespace cache_format;

namespace {

// cache_key with the root already canonical (the reader computes it once).
std::string key_for(const fs::path& image, const fs::path& canonical_root) {
  const fs::path p = fs::weakly_canonical(fs::absolute(image));
  if (!canonical_root.empty()) {
    const fs::path rel = p.lexically_relative(canonical_root);
    if (!rel.empty() && *rel.begin() != "..") return rel.generic_string();
  }
  return p.generic_string();
}

}  // namespace

std::string cache_key(const fs::path& image, const fs::path& root) {
  return key_for(image, root.empty() ? fs::path() : fs::weakly_canonical(fs::absolute(root)));
}

void file_stamp(const std::string& path, int64_t& size, int64_t& mtime_ns) {
  struct stat st;
  if (::stat(path.c_str(), &st) != 0) throw CacheError("cannot stat " + path + ": " + std::strerror(errno));
  size = static_cast<int64_t>(st.st_size);
  mtime_ns = static_cast<int64_t>(st.st_mtim.tv_sec) * 1000000000 + st.st_mtim.tv_nsec;
}

struct OracleCache::Impl {
  struct Entry {
    std::string key;
    int64_t size = 0, mtime_ns = 0;
    std::string error;
  };
  struct Shard {
    std::string path;
    const uint8_t* base = nullptr;
    size_t len = 0;
    bool complete = false;
    ShardHeader header;
  };
  std::string dir, root;
  fs::path canonical_root;
  CacheConfig cfg;
  int64_t C = 0, gh = 0, gw = 0, shard_size = 0;
  uint64_t entry_bytes = 0;
  bool complete = false;
  std::vector<Entry> entries;
  std::unordered_map<std::string, int64_t> index;
  std::vector<Shard> shards;
  // Per entry: its checksum verified in this process (1) or not yet (0).
  // Set once, by whichever loader thread reads the entry first.
  std::unique_ptr<std::atomic<uint8_t>[]> verified;

  ~Impl() {
    for (auto& s : shards)
      if (s.base) ::munmap(const_cast<uint8_t*>(s.base), s.len);
  }

  [[noreturn]] void fail(const std::string& image, const std::string& why) const {
    throw CacheError("oracle cache " + dir + ": " + image + ": " + why);
  }

  int64_t find(const std::string& image) const {
    const auto it = index.find(key_for(image, canonical_root));
    return it == index.end() ? -1 : it->second;
  }

  // The entry of an image, checked; throws naming the image otherwise.
  const uint16_t* entry(const std::string& image, bool check_stale) const {
    const int64_t i = find(image);
    if (i < 0)
      fail(image, "no cached oracle features for this image (key '" + key_for(image, canonical_root) +
                      "'); run `auxft cache-oracle` on its dataset and split");
    const Entry& e = entries[static_cast<size_t>(i)];
    const Shard& s = shards[static_cast<size_t>(i / shard_size)];
    if (!s.complete)
      fail(image, "its shard " + shard_name(i / shard_size) +
                      " is not written yet (the cache-oracle run was interrupted; run it again to resume)");
    if (!e.error.empty() || s.header.records[static_cast<size_t>(i % shard_size)].status != 0)
      fail(image, "the image could not be read when the cache was made (" + e.error + ")");
    if (check_stale) {
      int64_t size = 0, mtime = 0;
      try {
        file_stamp(image, size, mtime);
      } catch (const CacheError& err) {
        fail(image, std::string("stale entry: ") + err.what());
      }
      if (size != e.size || mtime != e.mtime_ns)
        fail(image, "stale entry: the file changed since it was cached (size " + std::to_string(e.size) + " -> " +
                        std::to_string(size) + ", mtime_ns " + std::to_string(e.mtime_ns) + " -> " +
                        std::to_string(mtime) + "); re-run `auxft cache-oracle` to update it");
    }
    const auto* data = reinterpret_cast<const uint16_t*>(s.base + s.header.data_offset +
                                                         entry_bytes * static_cast<uint64_t>(i % shard_size));
    verify_once(image, i, data);
    return data;
  }

  // Checks the entry's checksum the first time it is read: one pass over
  // bytes that are about to be read anyway (cost: docs/oracle_cache.md).
  void verify_once(const std::string& image, int64_t i, const uint16_t* data) const {
    std::atomic<uint8_t>& done = verified[static_cast<size_t>(i)];
    if (done.load(std::memory_order_acquire)) return;
    const Shard& s = shards[static_cast<size_t>(i / shard_size)];
    const int64_t slot = i % shard_size;
    if (fnv1a64(data, entry_bytes) != s.header.records[static_cast<size_t>(slot)].checksum)
      fail(image, "corrupt entry: checksum mismatch in " + s.path + ", entry " + std::to_string(slot) + " (key '" +
                      entries[static_cast<size_t>(i)].key +
                      "'); run `auxft cache-oracle` on this cache again to recompute it");
    done.store(1, std::memory_order_release);
  }
};

OracleCache OracleCache::open(const std::string& dir, const std::string& data_root) {
  auto impl = std::make_shared<Impl>();
  Impl& m = *impl;
  m.dir = dir;
  const std::string mpath = dir + "/" + kManifest;
  if (!fs::exists(mpath)) throw CacheError("oracle cache " + dir + ": no " + kManifest + " (not a cache folder?)");
  json j;
  uint8_t fp[8];
  ManifestShape shape;
  std::vector<std::pair<std::string, bool>> shard_info;  // file, complete
  std::string text;
  try {
    text = read_regular_file(mpath);
  } catch (const CacheError& e) {
    throw CacheError("oracle cache " + dir + ": " + e.what());
  }
  try {
    j = json::parse(text);
    if (j.value("format", "") != kFormatName || j.value("version", 0) != static_cast<int>(kVersion))
      throw CacheError("not an auxft oracle cache of version " + std::to_string(kVersion));
    shape = check_manifest_shape(j);  // before anything multiplies or allocates by them
    m.cfg = config_from_json(j.at("config"));
    m.gh = shape.grid_h;
    m.gw = shape.grid_w;
    m.root = data_root.empty() ? j.at("data").at("root").get<std::string>() : data_root;
    m.complete = j.at("complete").get<bool>();
    for (const auto& e : j.at("entries")) {
      const std::string at = "entries[" + std::to_string(m.entries.size()) + "]";
      Impl::Entry x;
      x.key = e.at("key").get<std::string>();
      x.size = manifest_int(e.at("size"), at + ".size", 0, INT64_MAX);
      x.mtime_ns = manifest_int(e.at("mtime_ns"), at + ".mtime_ns", INT64_MIN, INT64_MAX);
      x.error = e.value("error", "");
      if (!m.index.emplace(x.key, static_cast<int64_t>(m.entries.size())).second)
        throw CacheError(at + ".key '" + util::printable(x.key) + "' appears twice");
      m.entries.push_back(std::move(x));
    }
    fingerprint_bytes(j.at("fingerprint").get<std::string>(), fp);
    for (const auto& sj : j.at("shards")) {
      const int64_t k = static_cast<int64_t>(shard_info.size());
      const std::string at = "shards[" + std::to_string(k) + "]";
      const std::string file = sj.at("file").get<std::string>();
      if (!is_plain_file_name(file))
        throw CacheError(at + ".file '" + file + "' is not a plain file name in the cache folder");
      // first and count are implied by the position; written for readers of the JSON, checked here.
      if (sj.contains("first")) manifest_int(sj["first"], at + ".first", k * shape.shard_size, k * shape.shard_size);
      if (sj.contains("count")) manifest_int(sj["count"], at + ".count", shape.shard_count(k), shape.shard_count(k));
      shard_info.emplace_back(file, sj.at("complete").get<bool>());
    }
  } catch (const CacheError& e) {
    throw CacheError("oracle cache " + dir + ": " + mpath + ": " + e.what());
  } catch (const std::exception& e) {
    throw CacheError("oracle cache " + dir + ": malformed " + mpath + ": " + e.what());
  }
  m.canonical_root = m.root.empty() ? fs::path() : fs::weakly_canonical(fs::absolute(m.root));
  m.C = shape.channels;
  m.shard_size = shape.shard_size;
  m.entry_bytes = shape.entry_bytes();
  for (const auto& [file, complete] : shard_info) {
    Impl::Shard s;
    s.complete = complete;
    const int64_t k = static_cast<int64_t>(m.shards.size());
    s.path = dir + "/" + file;
    if (s.complete) {
      const std::string& path = s.path;
      int fd = -1;
      try {
        fd = open_regular_file(path);
      } catch (const CacheError& e) {
        throw CacheError("oracle cache " + dir + ": " + e.what());
      }
      struct stat st;
      if (::fstat(fd, &st) != 0) st.st_size = 0;
      s.len = static_cast<size_t>(st.st_size);
      if (static_cast<uint64_t>(st.st_size) != shape.shard_file_bytes(k)) {
        ::close(fd);
        throw CacheError("oracle cache " + dir + ": " + path + ": " + std::to_string(st.st_size) + " bytes, " +
                         mpath + " implies " + std::to_string(shape.shard_file_bytes(k)) + " (" +
                         std::to_string(shape.shard_count(k)) + " entries of " + std::to_string(m.entry_bytes) +
                         " bytes after the header)");
      }
      void* p = s.len ? ::mmap(nullptr, s.len, PROT_READ, MAP_SHARED, fd, 0) : MAP_FAILED;
      const std::string map_error = s.len ? std::strerror(errno) : "empty file";
      ::close(fd);
      if (p == MAP_FAILED) throw CacheError("oracle cache " + dir + ": cannot map " + path + ": " + map_error);
      s.base = static_cast<const uint8_t*>(p);
      m.shards.push_back(s);  // owned by impl from here on (unmapped on error too)
      Impl::Shard& sh = m.shards.back();
      const std::string why = decode_header(sh.base, sh.len, sh.len, sh.header);
      const int64_t count = std::min<int64_t>(m.shard_size, static_cast<int64_t>(m.entries.size()) - k * m.shard_size);
      if (!why.empty()) throw CacheError("oracle cache " + dir + ": " + path + ": " + why);
      if (std::memcmp(sh.header.fingerprint, fp, 8) != 0 || sh.header.first != static_cast<uint64_t>(k * m.shard_size) ||
          sh.header.count != static_cast<uint64_t>(count) || sh.header.entry_bytes != m.entry_bytes)
        throw CacheError("oracle cache " + dir + ": " + path + " does not match the manifest");
      for (int64_t i = 0; i < count; ++i) {
        const auto& e = m.entries[static_cast<size_t>(k * m.shard_size + i)];
        CacheImage im;
        im.key = e.key, im.size = e.size, im.mtime_ns = e.mtime_ns;
        if (sh.header.records[static_cast<size_t>(i)].stamp != stamp_of(im))
          throw CacheError("oracle cache " + dir + ": " + path + " slot " + std::to_string(i) +
                           " does not hold the manifest's image " + e.key);
      }
    } else {
      m.shards.push_back(s);
    }
  }
  m.verified = std::make_unique<std::atomic<uint8_t>[]>(m.entries.size());
  OracleCache c;
  c.impl_ = std::move(impl);
  return c;
}

const std::string& OracleCache::dir() const { return impl_->dir; }
const CacheConfig& OracleCache::config() const { return impl_->cfg; }
int64_t OracleCache::channels() const { return impl_->C; }
int64_t OracleCache::grid_h() const { return impl_->gh; }
int64_t OracleCache::grid_w() const { return impl_->gw; }
int64_t OracleCache::size() const { return static_cast<int64_t>(impl_->entries.size()); }
bool OracleCache::complete() const { return impl_->complete; }
bool OracleCache::contains(const std::string& image_path) const { return impl_->find(image_path) >= 0; }

const uint16_t* OracleCache::raw(const std::string& image_path, bool check_stale) const {
  return impl_->entry(image_path, check_stale);
}

Tensor OracleCache::get(const std::string& image_path, bool flip, bool check_stale) const {
  const uint16_t* src = impl_->entry(image_path, check_stale);
  const int64_t C = impl_->C, h = impl_->gh, w = impl_->gw;
  Tensor out = Tensor::empty({C, h, w});
  float* dst = out.data<float>();
  for (int64_t r = 0; r < C * h; ++r) {
    const uint16_t* s = src + r * w;
    float* d = dst + r * w;
    if (flip)
      for (int64_t x = 0; x < w; ++x) d[x] = core::half_to_float(s[w - 1 - x]);
    else
      for (int64_t x = 0; x < w; ++x) d[x] = core::half_to_float(s[x]);
  }
  return out;
}

std::vector<std::string> OracleCache::stale() const {
  std::vector<std::string> out;
  const fs::path root = impl_->root;
  for (const auto& e : impl_->entries) {
    const fs::path p = fs::path(e.key).is_absolute() ? fs::path(e.key) : root / e.key;
    int64_t size = 0, mtime = 0;
    try {
      file_stamp(p.string(), size, mtime);
    } catch (const CacheError&) {
      size = -1;
    }
    if (size != e.size || mtime != e.mtime_ns) out.push_back(e.key);
  }
  return out;
}

void OracleCache::check_compatible(const OracleInfo& oracle, int imgsz) const {
  const CacheConfig& c = impl_->cfg;
  std::string diff;
  if (c.oracle.name != oracle.name) diff += " oracle " + c.oracle.name + " (wanted " + oracle.name + ")";
  if (c.oracle.weights_hash != oracle.weights_hash)
    diff += " weights " + c.oracle.weights_hash + " (wanted " + oracle.weights_hash + ")";
  if (c.imgsz != imgsz) diff += " imgsz " + std::to_string(c.imgsz) + " (wanted " + std::to_string(imgsz) + ")";
  if (!diff.empty()) throw CacheError("oracle cache " + impl_->dir + " was made with" + diff);
}

}  // namespace auxft::oracle
