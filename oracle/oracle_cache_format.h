// Byte layout of the oracle cache files (internal to data/oracle_cache*.cpp;
// the format is documented for users in docs/oracle_cache.md).
//
// Shard file, little-endian:
//   0   char[8]  "AUXFTOC1"
//   8   u32      version (1)
//   12  u32      dtype (1 = IEEE binary16)
//   16  u32      C,  20 u32 h,  24 u32 w
//   28  u32      count: entries in this shard
//   32  u64      first: global index of entry 0 (= shard index * shard_size)
//   40  u64      entry_bytes = C*h*w*2
//   48  u64      data_offset: start of entry 0 (64 + 24*count rounded up to 4096)
//   56  u8[8]    fingerprint: first 8 bytes of the configuration's SHA-256
//   64  count x { u64 stamp, u64 checksum, u32 status, u32 0 }
//       stamp    = first 8 bytes (LE) of SHA-256(key '\0' size '\0' mtime_ns)
//       checksum = FNV-1a 64 of the entry's bytes
//       status   = 0 ok, 1 failed (the image could not be read; entry is zeros)
//   ... zeros up to data_offset, then count entries of entry_bytes (CHW halves).
#pragma once

#include <nlohmann/json.hpp>

#include <bit>
#include <cstdint>
#include <string>
#include <vector>

#include "oracle/oracle_cache.h"

namespace auxft::oracle::cache_format {

static_assert(std::endian::native == std::endian::little, "the cache format is little-endian");

inline constexpr char kMagic[8] = {'A', 'U', 'X', 'F', 'T', 'O', 'C', '1'};
inline constexpr uint32_t kVersion = 1;
inline constexpr uint32_t kDtypeF16 = 1;
inline constexpr uint64_t kHeaderBytes = 64, kRecordBytes = 24, kAlign = 4096;
inline constexpr const char* kManifest = "manifest.json";
inline constexpr const char* kFormatName = "auxft-oracle-cache";

struct Record {
  uint64_t stamp = 0, checksum = 0;
  uint32_t status = 0;
};

struct ShardHeader {
  uint32_t C = 0, h = 0, w = 0, count = 0;
  uint64_t first = 0, entry_bytes = 0, data_offset = 0;
  uint8_t fingerprint[8] = {0};
  std::vector<Record> records;
};

uint64_t data_offset_for(uint64_t count);
// The first data_offset bytes of a shard file.
std::string encode_header(const ShardHeader& h);
// Parses and checks a header: magic, version, dtype, sizes; `avail` bytes are
// readable at p, the file is `file_len` bytes long. Returns "" or what is wrong.
std::string decode_header(const uint8_t* p, uint64_t avail, uint64_t file_len, ShardHeader& h);

// The sizes a manifest implies, each bounded (oracle/oracle_cache.h, kMaxCache*).
struct ManifestShape {
  int64_t channels = 0, grid_h = 0, grid_w = 0, shard_size = 0, entries = 0, shards = 0;
  uint64_t entry_bytes() const;                 // 2 * C * h * w
  int64_t shard_count(int64_t k) const;         // entries of shard k
  uint64_t shard_file_bytes(int64_t k) const;   // the exact size of shard k's file
};
// Reads and bounds config.oracle.channels, config.grid, config.shard_size and
// the lengths of entries and shards (which must be ceil(entries / shard_size)).
// Throws CacheError naming the key, the value and the rule; nlohmann's
// exceptions for missing keys.
ManifestShape check_manifest_shape(const nlohmann::json& manifest);
// v as an integer in [lo, hi]; throws CacheError naming `key` otherwise
// (a float or a string included).
int64_t manifest_int(const nlohmann::json& v, const std::string& key, int64_t lo, int64_t hi);

uint64_t fnv1a64(const void* data, uint64_t n);
uint64_t stamp_of(const CacheImage& im);
std::string shard_name(int64_t k);  // "shard-00042.bin"

// The configuration as canonical JSON (keys sorted), its fingerprint (hex
// SHA-256 of the compact dump) and back.
nlohmann::json config_to_json(const CacheConfig& cfg, int64_t grid_h, int64_t grid_w);
CacheConfig config_from_json(const nlohmann::json& j);
std::string fingerprint_hex(const nlohmann::json& config);
// The first 8 bytes of a 64-digit hex SHA-256; throws CacheError on anything else.
void fingerprint_bytes(const std::string& hex, uint8_t out[8]);

// Opens a file read-only, refusing anything that is not a regular file (a
// FIFO would block open() forever, a device would read endlessly): the open
// itself does not block (O_NONBLOCK) and fstat decides. Returns the fd;
// throws CacheError naming the file.
int open_regular_file(const std::string& path);
// The whole content of a regular file (open_regular_file, then read).
std::string read_regular_file(const std::string& path);
// A shard file name from a manifest: a plain name in the cache folder (no
// '/', no "..", not empty), so that it cannot point anywhere else.
bool is_plain_file_name(const std::string& name);

// Writes bytes to path atomically: temp file in the same folder, fsync,
// rename, fsync of the folder. Throws CacheError.
void write_durable(const std::string& path, const std::string& bytes);
void fsync_dir(const std::string& dir);

}  // namespace auxft::oracle::cache_format
