// Shard headers, fingerprints and durable writes of the oracle cache (see
// oracle/oracle_cache_format.h).
#include "oracle/oracle_cache_format.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>

#include "util/sha256.h"
#include "util/atomic_file.h"
#include "util/write_error.h"

namespace auxft::oracle::cache_format {

namespace {

template <typename T>
void put(std::string& s, uint64_t off, T v) {
  std::memcpy(s.data() + off, &v, sizeof(T));
}
template <typename T>
T get(const uint8_t* p, uint64_t off) {
  T v;
  std::memcpy(&v, p + off, sizeof(T));
  return v;
}

std::string errno_str() { return std::strerror(errno); }

const char* file_kind(mode_t mode) {
  if (S_ISDIR(mode)) return "a directory";
  if (S_ISFIFO(mode)) return "a FIFO";
  if (S_ISSOCK(mode)) return "a socket";
  if (S_ISCHR(mode)) return "a character device";
  if (S_ISBLK(mode)) return "a block device";
  return "not a plain file";
}

int hex_digit(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

}  // namespace

uint64_t data_offset_for(uint64_t count) {
  const uint64_t n = kHeaderBytes + kRecordBytes * count;
  return (n + kAlign - 1) / kAlign * kAlign;
}

std::string encode_header(const ShardHeader& h) {
  std::string s(h.data_offset, '\0');
  std::memcpy(s.data(), kMagic, 8);
  put<uint32_t>(s, 8, kVersion);
  put<uint32_t>(s, 12, kDtypeF16);
  put<uint32_t>(s, 16, h.C);
  put<uint32_t>(s, 20, h.h);
  put<uint32_t>(s, 24, h.w);
  put<uint32_t>(s, 28, h.count);
  put<uint64_t>(s, 32, h.first);
  put<uint64_t>(s, 40, h.entry_bytes);
  put<uint64_t>(s, 48, h.data_offset);
  std::memcpy(s.data() + 56, h.fingerprint, 8);
  for (uint32_t i = 0; i < h.count; ++i) {
    const uint64_t o = kHeaderBytes + kRecordBytes * i;
    put<uint64_t>(s, o, h.records[i].stamp);
    put<uint64_t>(s, o + 8, h.records[i].checksum);
    put<uint32_t>(s, o + 16, h.records[i].status);
  }
  return s;
}

std::string decode_header(const uint8_t* p, uint64_t avail, uint64_t file_len, ShardHeader& h) {
  if (avail < kHeaderBytes || file_len < kHeaderBytes)
    return "file too short for a shard header (" + std::to_string(file_len) + " bytes)";
  if (std::memcmp(p, kMagic, 8) != 0) return "not a shard file (bad magic)";
  if (get<uint32_t>(p, 8) != kVersion) return "unsupported shard version " + std::to_string(get<uint32_t>(p, 8));
  if (get<uint32_t>(p, 12) != kDtypeF16) return "unsupported dtype code " + std::to_string(get<uint32_t>(p, 12));
  h.C = get<uint32_t>(p, 16);
  h.h = get<uint32_t>(p, 20);
  h.w = get<uint32_t>(p, 24);
  h.count = get<uint32_t>(p, 28);
  h.first = get<uint64_t>(p, 32);
  h.entry_bytes = get<uint64_t>(p, 40);
  h.data_offset = get<uint64_t>(p, 48);
  std::memcpy(h.fingerprint, p + 56, 8);
  // Bounded first: 2*C*h*w and entry_bytes*count then cannot wrap 64 bits.
  if (h.C < 1 || h.C > kMaxCacheChannels || h.h < 1 || h.h > kMaxCacheGrid || h.w < 1 || h.w > kMaxCacheGrid)
    return "entry shape " + std::to_string(h.C) + "x" + std::to_string(h.h) + "x" + std::to_string(h.w) +
           " out of range (channels 1.." + std::to_string(kMaxCacheChannels) + ", grid 1.." +
           std::to_string(kMaxCacheGrid) + " per side)";
  if (h.count > kMaxCacheShardSize)
    return "count " + std::to_string(h.count) + " is larger than " + std::to_string(kMaxCacheShardSize);
  if (h.entry_bytes != uint64_t{2} * h.C * h.h * h.w) return "entry size does not match C*h*w*2";
  if (h.data_offset != data_offset_for(h.count)) return "bad data offset";
  if (avail < h.data_offset) return "entry table extends beyond the bytes read";
  const uint64_t need = h.data_offset + h.entry_bytes * h.count;
  if (file_len < need)
    return "truncated: " + std::to_string(file_len) + " bytes, the header promises " + std::to_string(need);
  h.records.resize(h.count);
  for (uint32_t i = 0; i < h.count; ++i) {
    const uint64_t o = kHeaderBytes + kRecordBytes * i;
    h.records[i].stamp = get<uint64_t>(p, o);
    h.records[i].checksum = get<uint64_t>(p, o + 8);
    h.records[i].status = get<uint32_t>(p, o + 16);
  }
  return "";
}

uint64_t fnv1a64(const void* data, uint64_t n) {
  // 8 interleaved lanes over 64-bit words, folded at the end: the same value
  // on every run, ~8x faster than one byte-serial FNV chain.
  const auto* p = static_cast<const uint8_t*>(data);
  constexpr uint64_t kPrime = 0x100000001b3ull, kBasis = 0xcbf29ce484222325ull;
  uint64_t lane[8];
  for (int i = 0; i < 8; ++i) lane[i] = kBasis + static_cast<uint64_t>(i);
  uint64_t i = 0;
  for (; i + 64 <= n; i += 64)
    for (int k = 0; k < 8; ++k) {
      uint64_t v;
      std::memcpy(&v, p + i + 8 * k, 8);
      lane[k] = (lane[k] ^ v) * kPrime;
    }
  uint64_t h = kBasis;
  for (int k = 0; k < 8; ++k) h = (h ^ lane[k]) * kPrime;
  for (; i < n; ++i) h = (h ^ p[i]) * kPrime;
  return (h ^ n) * kPrime;
}

uint64_t stamp_of(const CacheImage& im) {
  const std::string s = im.key + '\0' + std::to_string(im.size) + '\0' + std::to_string(im.mtime_ns);
  const std::string hex = util::sha256_hex(s.data(), s.size());
  uint8_t b[8];
  fingerprint_bytes(hex, b);
  uint64_t v;
  std::memcpy(&v, b, 8);
  return v;
}

std::string shard_name(int64_t k) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "shard-%05lld.bin", static_cast<long long>(k));
  return buf;
}

nlohmann::json config_to_json(const CacheConfig& cfg, int64_t grid_h, int64_t grid_w) {
  nlohmann::json j;
  j["oracle"] = {{"name", cfg.oracle.name},
                 {"weights_hash", cfg.oracle.weights_hash},
                 {"output", cfg.oracle.output},
                 {"channels", cfg.oracle.channels},
                 {"patch", cfg.oracle.patch},
                 {"normalisation", cfg.oracle.normalisation}};
  j["imgsz"] = cfg.imgsz;
  j["grid"] = {grid_h, grid_w};
  j["letterbox"] = {{"function", "resize_long_side + letterbox_square (data/transforms.h)"},
                    {"resize", cfg.resize},
                    {"auto", false},
                    {"scaleup", false},
                    {"square", true},
                    {"center", true},
                    {"pad_value", 114}};
  j["input"] = "RGB, x/255, CHW";
  j["dtype"] = "float16";
  j["layout"] = "CHW";
  j["shard_size"] = cfg.shard_size;
  return j;
}

CacheConfig config_from_json(const nlohmann::json& j) {
  CacheConfig c;
  const auto& o = j.at("oracle");
  c.oracle.name = o.at("name").get<std::string>();
  c.oracle.weights_hash = o.at("weights_hash").get<std::string>();
  c.oracle.output = o.at("output").get<std::string>();
  c.oracle.channels = o.at("channels").get<int64_t>();
  c.oracle.patch = o.at("patch").get<int64_t>();
  c.oracle.normalisation = o.at("normalisation").get<std::string>();
  c.imgsz = j.at("imgsz").get<int>();
  c.resize = j.at("letterbox").at("resize").get<std::string>();
  c.shard_size = j.at("shard_size").get<int64_t>();
  return c;
}

std::string fingerprint_hex(const nlohmann::json& config) {
  const std::string s = config.dump();
  return util::sha256_hex(s.data(), s.size());
}

void fingerprint_bytes(const std::string& hex, uint8_t out[8]) {
  const bool hex64 = hex.size() == 64 && std::all_of(hex.begin(), hex.end(), [](char c) { return hex_digit(c) >= 0; });
  if (!hex64) throw CacheError("fingerprint '" + hex + "' is not a 64-digit hex SHA-256");
  for (int i = 0; i < 8; ++i) out[i] = static_cast<uint8_t>(16 * hex_digit(hex[2 * i]) + hex_digit(hex[2 * i + 1]));
}

int open_regular_file(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) throw CacheError("cannot open " + path + ": " + errno_str());
  struct stat st;
  if (::fstat(fd, &st) != 0) {
    const std::string why = errno_str();
    ::close(fd);
    throw CacheError("cannot stat " + path + ": " + why);
  }
  if (!S_ISREG(st.st_mode)) {
    ::close(fd);
    throw CacheError(path + " is not a regular file (" + file_kind(st.st_mode) + ")");
  }
  return fd;
}

std::string read_regular_file(const std::string& path) {
  const int fd = open_regular_file(path);
  std::string out;
  char buf[1 << 16];
  for (;;) {
    const ssize_t r = ::read(fd, buf, sizeof buf);
    if (r < 0 && errno == EINTR) continue;
    if (r < 0) {
      const std::string why = errno_str();
      ::close(fd);
      throw CacheError("cannot read " + path + ": " + why);
    }
    if (r == 0) break;
    out.append(buf, static_cast<size_t>(r));
  }
  ::close(fd);
  return out;
}

bool is_plain_file_name(const std::string& name) {
  return !name.empty() && name.find('/') == std::string::npos && name.find('\0') == std::string::npos &&
         name.find("..") == std::string::npos && name != ".";
}

void fsync_dir(const std::string& dir) {
  const int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY);
  if (fd < 0) throw CacheError("oracle cache: cannot open folder " + dir + ": " + errno_str());
  const int rc = ::fsync(fd);
  ::close(fd);
  if (rc != 0) throw CacheError("oracle cache: fsync of folder " + dir + " failed: " + errno_str());
}

void write_durable(const std::string& path, const std::string& bytes) {
  const std::string tmp = util::temp_path_for(path).string();
  const int fd = ::open(tmp.c_str(), O_CREAT | O_TRUNC | O_WRONLY, 0644);
  if (fd < 0) throw CacheError("oracle cache: " + util::write_error_message(path, errno));
  uint64_t done = 0;
  while (done < bytes.size()) {
    const ssize_t w = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) {
      const int err = w == 0 ? ENOSPC : errno;
      ::close(fd);
      ::unlink(tmp.c_str());
      throw CacheError("oracle cache: " + util::write_error_message(path, err));
    }
    done += static_cast<uint64_t>(w);
  }
  // fsync and close report a deferred ENOSPC/EIO; the fd is closed either way.
  int err = ::fsync(fd) != 0 ? errno : 0;
  if (::close(fd) != 0 && err == 0) err = errno;
  if (err != 0) {
    ::unlink(tmp.c_str());
    throw CacheError("oracle cache: " + util::write_error_message(path, err));
  }
  try {
    util::commit_file(tmp, path);  // the one rename, with the kill-test fault hook
  } catch (const std::exception& e) {
    throw CacheError(std::string("oracle cache: ") + e.what());
  }
  const std::string parent = std::filesystem::path(path).parent_path().string();
  fsync_dir(parent.empty() ? "." : parent);
}

}  // namespace auxft::oracle::cache_format
