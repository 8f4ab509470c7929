// Bounds of the oracle cache's manifest and shard header (issue 15): every
// number that sizes something is checked before it is multiplied or
// allocated by, and the error names the manifest file, the key and the value.
// (The 10^8 bound on the entry count is not exercised: a manifest that long
// is gigabytes of JSON.)
#include <cstring>
#include <functional>
#include <nlohmann/json.hpp>

#include "oracle/oracle_cache_format.h"
#include "oracle_cache_fixture.h"

namespace auxft::oracle {
namespace {

using namespace testing;
using nlohmann::json;

std::string open_error(const fs::path& cache) {
  return cache_error_of([&] { OracleCache::open(cache.string()); });
}

struct BadManifest {
  std::string what;
  std::function<void(json&)> edit;
  std::vector<std::string> parts;  // in the error, besides the manifest's path
};

TEST(OracleCacheBounds, ManifestNumbersOutOfRangeAreRefusedByKey) {
  const fs::path dir = fresh_dir();
  Fixture f(dir);  // 11 images, shards of 3, 384 channels on a 4x4 grid
  const fs::path c = dir / "c";
  write_oracle_cache(c.string(), f.cfg, f.images, f.oracle, f.opt);
  const json good = read_manifest(c);
  const std::vector<BadManifest> cases = {
      {"channels", [](json& m) { m["config"]["oracle"]["channels"] = 5000; },
       {"config.oracle.channels: 5000 is out of range (must be 1..4096)"}},
      // 2^62 channels: 2*C*h*w wrapped to 0 before the bound.
      {"channels wrapping", [](json& m) { m["config"]["oracle"]["channels"] = int64_t{1} << 62; },
       {"config.oracle.channels: 4611686018427387904 is out of range"}},
      {"channels float", [](json& m) { m["config"]["oracle"]["channels"] = 1e30; },
       {"config.oracle.channels: expected an integer, got 1e+30"}},
      {"grid h", [](json& m) { m["config"]["grid"][0] = 147; }, {"config.grid[0]: 147 is out of range (must be 1..146)"}},
      {"grid w", [](json& m) { m["config"]["grid"][1] = 0; }, {"config.grid[1]: 0 is out of range"}},
      {"grid shape", [](json& m) { m["config"]["grid"] = json::array({4}); }, {"config.grid: expected [h, w], got [4]"}},
      {"shard_size 0", [](json& m) { m["config"]["shard_size"] = 0; },
       {"config.shard_size: 0 is out of range (must be 1..1048576)"}},
      // INT64_MAX: entries + shard_size - 1 overflowed before the bound.
      {"shard_size huge", [](json& m) { m["config"]["shard_size"] = INT64_MAX; },
       {"config.shard_size: 9223372036854775807 is out of range"}},
      {"shard_size unsigned", [](json& m) { m["config"]["shard_size"] = UINT64_MAX; },
       {"config.shard_size: 18446744073709551615 is out of range"}},
      {"shard table short", [](json& m) { m["shards"].erase(3); },
       {"shards: 3 shards for 11 entries in shards of 3 (must be 4)"}},
      {"entry size", [](json& m) { m["entries"][5]["size"] = -1; }, {"entries[5].size: -1 is out of range"}},
      {"entry mtime", [](json& m) { m["entries"][2]["mtime_ns"] = "now"; },
       {"entries[2].mtime_ns: expected an integer, got \"now\""}},
      {"duplicate key", [](json& m) { m["entries"][4]["key"] = m["entries"][3]["key"]; },
       {"entries[4].key '", "' appears twice"}},
      {"shard first", [](json& m) { m["shards"][1]["first"] = 4; }, {"shards[1].first: 4 is out of range (must be 3)"}},
      {"shard count", [](json& m) { m["shards"][3]["count"] = 3; }, {"shards[3].count: 3 is out of range (must be 2)"}},
  };
  const std::string manifest = (c / "manifest.json").string();
  for (const BadManifest& bad : cases) {
    SCOPED_TRACE(bad.what);
    json m = good;
    bad.edit(m);
    write_manifest(c, m);
    const std::string why = open_error(c);
    expect_has(why, manifest);
    for (const std::string& part : bad.parts) expect_has(why, part);
  }
  write_manifest(c, good);
  EXPECT_NO_THROW(OracleCache::open(c.string()));
}

TEST(OracleCacheBounds, ShardFileOfAnotherSizeThanTheManifestImpliesIsRefused) {
  const fs::path dir = fresh_dir();
  Fixture f(dir);
  const fs::path c = dir / "c";
  write_oracle_cache(c.string(), f.cfg, f.images, f.oracle, f.opt);
  const fs::path shard = c / "shard-00003.bin";
  const std::string bytes = read_text(shard);
  // The last shard holds 2 entries: 4096 header bytes + 2 x 12288.
  ASSERT_EQ(bytes.size(), 4096u + 2 * 12288u);
  for (const std::string& changed : {bytes + "x", bytes.substr(0, bytes.size() - 1)}) {
    write_text(shard, changed);
    const std::string why = open_error(c);
    expect_has(why, shard.string() + ": " + std::to_string(changed.size()) + " bytes");
    expect_has(why, "manifest.json implies 28672 (2 entries of 12288 bytes");
  }
  write_text(shard, bytes);
  EXPECT_NO_THROW(OracleCache::open(c.string()));
}

TEST(OracleCacheBounds, ShardHeaderShapeOutOfRangeIsRefused) {
  const fs::path dir = fresh_dir();
  Fixture f(dir);
  const fs::path c = dir / "c";
  write_oracle_cache(c.string(), f.cfg, f.images, f.oracle, f.opt);
  const fs::path shard = c / "shard-00000.bin";
  std::string bytes = read_text(shard);
  const uint32_t huge = 0x80000000u;
  std::memcpy(bytes.data() + 16, &huge, 4);  // C
  write_text(shard, bytes);
  const std::string why = open_error(c);
  expect_has(why, shard.string());
  expect_has(why, "entry shape 2147483648x4x4 out of range (channels 1..4096, grid 1..146 per side)");
}

// A header whose 2*C*h*w wraps to 0 in 64 bits (C = h = w = 2^31) and claims
// entry_bytes 0: without the bounds it decoded as a valid one-entry shard.
TEST(OracleCacheBounds, ShardHeaderWhoseEntrySizeWrapsIsRefused) {
  namespace fmt = cache_format;
  fmt::ShardHeader h;
  h.C = h.h = h.w = 0x80000000u;
  h.count = 1;
  h.entry_bytes = 0;
  h.data_offset = fmt::data_offset_for(1);
  h.records.resize(1);
  const std::string file = fmt::encode_header(h);
  fmt::ShardHeader out;
  const std::string why =
      fmt::decode_header(reinterpret_cast<const uint8_t*>(file.data()), file.size(), file.size(), out);
  expect_has(why, "entry shape 2147483648x2147483648x2147483648 out of range");
  h.C = 384, h.h = h.w = 4, h.count = kMaxCacheShardSize + 1;  // more than 2^20 entries
  h.entry_bytes = 12288;
  h.data_offset = fmt::data_offset_for(h.count);
  h.records.resize(h.count);
  const std::string big = fmt::encode_header(h);
  expect_has(fmt::decode_header(reinterpret_cast<const uint8_t*>(big.data()), big.size(), UINT64_MAX, out),
             "count 1048577 is larger than 1048576");
}

TEST(OracleCacheBounds, WriterRefusesWhatTheReaderWouldRefuse) {
  CacheConfig cfg;
  cfg.oracle.name = "wide";
  cfg.oracle.patch = 14;
  cfg.oracle.channels = 4096;
  cfg.imgsz = 56;
  cfg.shard_size = 3;
  EXPECT_NO_THROW(check_cache_config(cfg));
  cfg.oracle.channels = 4097;
  auto error_of = [&] {
    try {
      check_cache_config(cfg);
    } catch (const CacheError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  expect_has(error_of(), "4097 channels");
  expect_has(error_of(), "at most 4096 channels");
  cfg.oracle.channels = 384;
  cfg.oracle.patch = 7;
  cfg.imgsz = 2044;  // 292 cells per side
  expect_has(error_of(), "292-cell grid");
  cfg.oracle.patch = 14;
  cfg.imgsz = 56;
  cfg.shard_size = kMaxCacheShardSize + 1;
  expect_has(error_of(), "shard size 1048577 must be in 1..1048576");
}

}  // namespace
}  // namespace auxft::oracle
