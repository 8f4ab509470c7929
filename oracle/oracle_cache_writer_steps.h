// The steps of writing the oracle cache (internal to oracle/oracle_cache_*.cpp;
// the run order is in oracle/oracle_cache_writer.cpp): the plan of one run,
// the check of a shard on disk, the computation of a shard, the manifest.
#pragma once

#include <unistd.h>

#include <algorithm>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "oracle/oracle_cache_format.h"
#include "util/progress.h"

namespace auxft::oracle::cache_writer {

using nlohmann::json;

// What one run writes: folder, configuration, shard geometry.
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
bool pread_all(int fd, void* data, uint64_t len, uint64_t off);

// What of shard k on disk can be kept.
struct ShardCheck {
  bool usable = false;     // header and every slot's stamp match the plan
  cache_format::ShardHeader header;
  std::vector<bool> keep;  // per slot: checksum verified (a failed entry: and its reason known)
  int64_t corrupt = 0;     // slots whose checksum failed
  int64_t kept() const { return usable ? std::count(keep.begin(), keep.end(), true) : 0; }
  bool all_kept() const { return usable && kept() == static_cast<int64_t>(keep.size()); }
};

// Checks shard k against the plan and verifies every entry's checksum (a
// full read of the file: what a rerun costs). Throws CacheError when the
// path is something other than a regular file.
ShardCheck check_shard(const Plan& p, int64_t k, const std::vector<CacheImage>& images,
                       const std::map<std::string, std::string>& old_errors);

// Writes shard k into a temp file and renames it into place: the entries
// `old` keeps are copied from the file on disk, the others computed.
void compute_shard(const Plan& p, int64_t k, const std::vector<CacheImage>& images, Oracle& oracle,
                   const CacheWriteOptions& opt, const CacheImageLoader& load, Progress* bar, CacheWriteReport& rep,
                   std::map<std::string, std::string>& errors, const ShardCheck& old);

// The manifest of the plan: every entry (failed ones with their reason) and
// each shard's completeness.
json build_manifest(const Plan& p, const CacheWriteOptions& opt, const std::vector<CacheImage>& images,
                    const std::map<std::string, std::string>& errors, const std::vector<bool>& complete);
void write_manifest(const Plan& p, const json& m);  // durable, atomic

// The parts of an earlier run's manifest the writer uses.
struct OldManifest {
  bool present = false;  // a manifest of this format that could be read
  std::string fingerprint;
  json config;
  std::map<std::string, std::string> errors;  // key -> why the image could not be read
};

// Rank 0's preparation of the folder: the earlier run's manifest (a cache of
// another configuration is refused, or removed with --overwrite), then the
// leftovers of killed runs.
OldManifest prepare_folder(const Plan& p, const CacheWriteOptions& opt);

}  // namespace auxft::oracle::cache_writer
