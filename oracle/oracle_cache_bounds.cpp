// The bounds of an oracle-cache manifest (oracle/oracle_cache_format.h,
// check_manifest_shape): every number that sizes something is an integer in
// its range before any product of them is formed.
#include <algorithm>
#include <string>

#include "oracle/oracle_cache_format.h"

namespace auxft::oracle::cache_format {

using nlohmann::json;

int64_t manifest_int(const json& v, const std::string& key, int64_t lo, int64_t hi) {
  // is_number_integer: a float such as 1e30 would be undefined behaviour in get<int64_t>().
  if (!v.is_number_integer()) throw CacheError(key + ": expected an integer, got " + v.dump());
  const bool too_big = v.is_number_unsigned() && v.get<uint64_t>() > static_cast<uint64_t>(hi);
  const std::string text = v.dump();
  if (too_big || v.get<int64_t>() < lo || v.get<int64_t>() > hi)
    throw CacheError(key + ": " + text + " is out of range (must be " +
                     (lo == hi ? std::to_string(lo) : std::to_string(lo) + ".." + std::to_string(hi)) + ")");
  return v.get<int64_t>();
}

namespace {

// A JSON array under `key` with at most `most` elements.
const json& bounded_array(const json& j, const std::string& key, size_t most) {
  const json& a = j.at(key);
  if (!a.is_array()) throw CacheError(key + ": expected an array, got " + std::string(a.type_name()));
  if (a.size() > most)
    throw CacheError(key + ": " + std::to_string(a.size()) + " elements, at most " + std::to_string(most) +
                     " are allowed");
  return a;
}

}  // namespace

ManifestShape check_manifest_shape(const json& j) {
  const json& config = j.at("config");
  const json& grid = config.at("grid");
  if (!grid.is_array() || grid.size() != 2) throw CacheError("config.grid: expected [h, w], got " + grid.dump());
  ManifestShape s;
  s.channels = manifest_int(config.at("oracle").at("channels"), "config.oracle.channels", 1, kMaxCacheChannels);
  s.grid_h = manifest_int(grid[0], "config.grid[0]", 1, kMaxCacheGrid);
  s.grid_w = manifest_int(grid[1], "config.grid[1]", 1, kMaxCacheGrid);
  s.shard_size = manifest_int(config.at("shard_size"), "config.shard_size", 1, kMaxCacheShardSize);
  s.entries = static_cast<int64_t>(bounded_array(j, "entries", kMaxCacheEntries).size());
  s.shards = static_cast<int64_t>(bounded_array(j, "shards", kMaxCacheEntries).size());
  const int64_t want = (s.entries + s.shard_size - 1) / s.shard_size;
  if (s.shards != want)
    throw CacheError("shards: " + std::to_string(s.shards) + " shards for " + std::to_string(s.entries) +
                     " entries in shards of " + std::to_string(s.shard_size) + " (must be " + std::to_string(want) +
                     ")");
  return s;
}

uint64_t ManifestShape::entry_bytes() const {
  return uint64_t{2} * static_cast<uint64_t>(channels) * static_cast<uint64_t>(grid_h) * static_cast<uint64_t>(grid_w);
}

int64_t ManifestShape::shard_count(int64_t k) const { return std::min(shard_size, entries - k * shard_size); }

uint64_t ManifestShape::shard_file_bytes(int64_t k) const {
  const auto n = static_cast<uint64_t>(shard_count(k));
  return data_offset_for(n) + entry_bytes() * n;
}

}  // namespace auxft::oracle::cache_format
