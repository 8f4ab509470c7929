// Data safety of the oracle cache: corrupt entries are detected on read and
// recomputed by a rerun; transient failures (out of memory, resource errors)
// stop the run instead of being recorded as unreadable images; sizes are
// validated before anything is written; shard files that are not regular
// files and manifest entries that point outside the cache folder are refused.
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <nlohmann/json.hpp>
#include <system_error>
#include <thread>

#include "data/loader.h"
#include "data/yolo_dataset.h"
#include "oracle_cache_fixture.h"

namespace auxft::oracle {
namespace {

using namespace testing;
using data::Batch;
using data::DataLoader;
using data::DataYaml;
using data::LoaderOptions;
using data::Sample;
using data::ScanOptions;
using data::YoloDataset;

constexpr uint64_t kDataOffset = 4096;              // 64 + 24 * 3 rounded up to 4096
constexpr uint64_t kEntryBytes = 2 * 384 * 4 * 4;  // one float16 [384, 4, 4] entry

// Overwrites `n` bytes in the middle of entry `slot` of a shard file.
void scribble_mid_entry(const fs::path& shard, uint64_t slot, size_t n = 16) {
  std::string s = read_text(shard);
  const uint64_t at = kDataOffset + slot * kEntryBytes + kEntryBytes / 2;
  ASSERT_LE(at + n, s.size());
  for (size_t i = 0; i < n; ++i) s[at + i] = static_cast<char>(0x7B);  // float16 0x7B7B = 61280
  write_text(shard, s);
}

TEST(OracleCacheSafety, CorruptBytesMidShardFailTheReadNamingTheEntry) {
  const fs::path dir = fresh_dir();
  Fixture f(dir);
  const fs::path cache_dir = dir / "cache";
  write_oracle_cache(cache_dir.string(), f.cfg, f.images, f.oracle, f.opt);
  scribble_mid_entry(cache_dir / "shard-00001.bin", 1);  // image 4 = images/train/t4.png
  const OracleCache cache = OracleCache::open(cache_dir.string());
  const std::string why = cache_error_of([&] { cache.get(f.images[4].path); });
  expect_has(why, "checksum");
  expect_has(why, (cache_dir / "shard-00001.bin").string());
  expect_has(why, "images/train/t4.png");
  expect_has(why, "cache-oracle");
  // Every read of it fails, not only the first; raw() is checked the same way.
  expect_has(cache_error_of([&] { cache.raw(f.images[4].path); }), "checksum");
  expect_has(cache_error_of([&] { cache.get(f.images[4].path, /*flip=*/true); }), "checksum");
  // The neighbours in the same shard are intact and read fine.
  EXPECT_NO_THROW(cache.get(f.images[3].path));
  EXPECT_NO_THROW(cache.get(f.images[5].path));
}

TEST(OracleCacheSafety, CorruptEntryStopsTheLoaderInsteadOfTrainingOnIt) {
  const fs::path dir = fresh_dir();
  Fixture f(dir, {"train"});
  const fs::path cache_dir = dir / "cache";
  write_oracle_cache(cache_dir.string(), f.cfg, f.images, f.oracle, f.opt);
  scribble_mid_entry(cache_dir / "shard-00002.bin", 0);  // image 6 = images/train/t6.png
  auto cache = std::make_shared<OracleCache>(OracleCache::open(cache_dir.string()));
  ScanOptions scan;
  scan.quiet = true;
  scan.labels.lenient = true;
  auto ds = std::make_shared<const YoloDataset>(YoloDataset::from_yaml(DataYaml::load(f.yaml.string()), "train", scan));
  LoaderOptions lo;
  lo.imgsz = kImgsz;
  lo.batch_size = 4;
  lo.workers = 2;
  DataLoader loader(ds, lo, [cache](int64_t, const Sample& s, bool) { return cache->get(s.image); });
  Batch b;
  const std::string why = cache_error_of([&] {
    while (loader.next(b)) {
    }
  });
  expect_has(why, "images/train/t6.png");
  expect_has(why, "checksum");
}

TEST(OracleCacheSafety, RerunRecomputesCorruptEntriesAndKeepsTheGoodOnes) {
  const fs::path dir = fresh_dir();
  Fixture f(dir);
  const std::string full = (dir / "full").string(), c = (dir / "c").string();
  write_oracle_cache(full, f.cfg, f.images, f.oracle, f.opt);
  write_oracle_cache(c, f.cfg, f.images, f.oracle, f.opt);
  scribble_mid_entry(c + "/shard-00001.bin", 1);
  scribble_mid_entry(c + "/shard-00003.bin", 0);
  const CacheWriteReport rep = write_oracle_cache(c, f.cfg, f.images, f.oracle, f.opt);
  EXPECT_EQ(rep.computed, 2);  // only the two bad entries
  EXPECT_EQ(rep.reused, 9);
  EXPECT_EQ(rep.shards_written, 2);
  EXPECT_EQ(rep.shards_reused, 2);
  expect_has(rep.summary(), "2 recomputed (checksum mismatch)");
  expect_identical_dirs(full, c);
  const OracleCache cache = OracleCache::open(c);
  for (const CacheImage& im : f.images) EXPECT_NO_THROW(cache.get(im.path)) << im.key;
  // A clean rerun recomputes nothing and reports no mismatch.
  const CacheWriteReport again = write_oracle_cache(c, f.cfg, f.images, f.oracle, f.opt);
  EXPECT_EQ(again.computed, 0);
  EXPECT_EQ(again.summary().find("checksum mismatch"), std::string::npos) << again.summary();
}

// Loads like the default loader, except that image `bad` throws `Err`.
template <typename Err>
CacheImageLoader loader_failing_on(const CacheConfig& cfg, std::string bad, Err err) {
  const CacheImageLoader load = default_cache_loader(cfg);
  return [load, bad, err](const CacheImage& im) {
    if (im.key == bad) throw err;
    return load(im);
  };
}

TEST(OracleCacheSafety, OutOfMemoryWhileLoadingStopsTheRunAndIsRetried) {
  const fs::path dir = fresh_dir();
  Fixture f(dir);
  const std::string full = (dir / "full").string(), c = (dir / "c").string();
  write_oracle_cache(full, f.cfg, f.images, f.oracle, f.opt);
  CacheWriteOptions opt = f.opt;
  opt.load = loader_failing_on(f.cfg, f.images[4].key, std::bad_alloc());
  const std::string why = cache_error_of([&] { write_oracle_cache(c, f.cfg, f.images, f.oracle, opt); });
  expect_has(why, f.images[4].path);
  expect_has(why, "out of memory");
  expect_has(why, "again");
  // Nothing recorded for it: its shard is not written, its entry has no error.
  EXPECT_FALSE(fs::exists(c + "/shard-00001.bin"));
  const nlohmann::json m = read_manifest(c);
  for (const auto& e : m["entries"]) EXPECT_FALSE(e.contains("error")) << e.dump();
  // A rerun retries it and ends as an uninterrupted run.
  const CacheWriteReport rep = write_oracle_cache(c, f.cfg, f.images, f.oracle, f.opt);
  EXPECT_EQ(rep.failed, 0);
  EXPECT_EQ(rep.computed, 8);
  expect_identical_dirs(full, c);
}

TEST(OracleCacheSafety, ResourceErrorsWhileLoadingAreNotRecordedAsBadImages) {
  const fs::path dir = fresh_dir();
  Fixture f(dir);
  const std::string c = (dir / "c").string();
  CacheWriteOptions opt = f.opt;
  opt.load = loader_failing_on(f.cfg, f.images[0].key, std::system_error(EMFILE, std::generic_category(), "open"));
  const std::string why = cache_error_of([&] { write_oracle_cache(c, f.cfg, f.images, f.oracle, opt); });
  expect_has(why, f.images[0].path);
  expect_has(why, "open");
  const nlohmann::json m = read_manifest(c);  // a named copy: a range-for over a temporary's member dangles
  for (const auto& e : m["entries"]) EXPECT_FALSE(e.contains("error")) << e.dump();
}

// An oracle that runs out of memory on every call.
struct HungryOracle : Oracle {
  BuiltinOracle inner;
  const OracleInfo& info() const override { return inner.info(); }
  Tensor compute(const Tensor&) override { throw std::bad_alloc(); }
};

TEST(OracleCacheSafety, OutOfMemoryInTheOracleIsAClearError) {
  const fs::path dir = fresh_dir();
  Fixture f(dir);
  HungryOracle oracle;
  CacheWriteOptions opt = f.opt;
  opt.batch = 2;
  const std::string why = cache_error_of([&] { write_oracle_cache((dir / "c").string(), f.cfg, f.images, oracle, opt); });
  expect_has(why, "out of memory");
  expect_has(why, f.images[0].key);
  expect_has(why, f.images[1].key);
  expect_has(why, "--batch");
}

TEST(OracleCacheSafety, EveryImageFailedIsAnError) {
  const fs::path dir = fresh_dir();
  Fixture f(dir);
  CacheWriteOptions opt = f.opt;
  opt.load = [](const CacheImage&) -> Tensor { throw CacheError("cannot decode image"); };
  const std::string c = (dir / "c").string();
  const std::string why = cache_error_of([&] { write_oracle_cache(c, f.cfg, f.images, f.oracle, opt); });
  expect_has(why, "all 11 images failed");
  expect_has(why, "cannot decode image");
  expect_has(why, f.images[0].key);
  // A rerun keeps the (permanent) failures and fails the same way.
  expect_has(cache_error_of([&] { write_oracle_cache(c, f.cfg, f.images, f.oracle, f.opt); }), "all 11 images failed");
}

TEST(OracleCacheSafety, SizesAreValidatedBeforeAnythingIsWritten) {
  const fs::path dir = fresh_dir();
  Fixture f(dir);
  const std::vector<CacheImage> one{f.images[0]};
  int loads = 0;
  CacheWriteOptions opt = f.opt;
  opt.load = [&loads](const CacheImage&) -> Tensor {
    ++loads;
    throw CacheError("not loaded in this test");
  };
  const std::string c = (dir / "c").string();
  auto attempt = [&](int imgsz, int64_t shard_size) {
    CacheConfig cfg = f.cfg;
    cfg.imgsz = imgsz;
    cfg.shard_size = shard_size;
    return cache_error_of([&] { write_oracle_cache(c, cfg, one, f.oracle, opt); });
  };
  std::string why = attempt(14000, 3);
  expect_has(why, "14000");
  expect_has(why, "2048");
  why = attempt(50, 3);
  expect_has(why, "50");
  expect_has(why, "multiple of 14");
  expect_has(attempt(0, 3), "imgsz 0");
  why = attempt(672, 100000);
  expect_has(why, "shard size 100000");
  expect_has(why, "GiB");
  expect_has(attempt(56, 0), "shard size 0");
  EXPECT_EQ(loads, 0);
  EXPECT_FALSE(fs::exists(c + "/shard-00000.bin"));
  // The shard bound at 672 (1,769,472 bytes per entry): 2427 entries fit in 4 GiB, 2428 do not.
  CacheConfig cfg = f.cfg;
  cfg.imgsz = 672;
  cfg.shard_size = 2427;
  EXPECT_NO_THROW(check_cache_config(cfg));
  cfg.shard_size = 2428;
  expect_has(cache_error_of([&] { check_cache_config(cfg); }), "at most 2427 images per shard");
  cfg.shard_size = 64;
  cfg.imgsz = 2044;  // the largest multiple of 14 within the bound
  EXPECT_NO_THROW(check_cache_config(cfg));
  if (fs::exists(c)) {
    for (const auto& e : fs::directory_iterator(c))
      EXPECT_EQ(e.path().filename().string().find("shard-"), std::string::npos) << e.path();
  }
}

// Runs fn(), which must throw a CacheError mentioning `part` within a few
// seconds. A helper thread opens `fifo` for writing once a reader blocks on
// it, so a check that wrongly opens the FIFO fails the test instead of hanging.
template <typename Fn>
void expect_quick_refusal(const fs::path& fifo, const std::string& part, Fn&& fn) {
  std::atomic<bool> done{false};
  std::thread unblock([&] {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(3);
    while (!done && std::chrono::steady_clock::now() < deadline)
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    while (!done) {  // a blocked reader: release it (O_NONBLOCK succeeds only when one waits)
      const int fd = ::open(fifo.c_str(), O_WRONLY | O_NONBLOCK);
      if (fd >= 0) ::close(fd);
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  });
  const auto t0 = std::chrono::steady_clock::now();
  const std::string why = cache_error_of(fn);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  done = true;
  unblock.join();
  expect_has(why, fifo.string());
  expect_has(why, part);
  EXPECT_LT(seconds, 2.0) << "blocked on the FIFO";
}

TEST(OracleCacheSafety, ShardOrManifestThatIsAFifoIsRefusedWithoutBlocking) {
  const fs::path dir = fresh_dir();
  Fixture f(dir);
  const fs::path c = dir / "c";
  write_oracle_cache(c.string(), f.cfg, f.images, f.oracle, f.opt);
  const fs::path shard = c / "shard-00001.bin";
  fs::remove(shard);
  ASSERT_EQ(::mkfifo(shard.c_str(), 0644), 0) << std::strerror(errno);
  expect_quick_refusal(shard, "not a regular file", [&] { OracleCache::open(c.string()); });
  expect_quick_refusal(shard, "not a regular file", [&] { write_oracle_cache(c.string(), f.cfg, f.images, f.oracle, f.opt); });
  fs::remove(shard);
  const fs::path manifest = c / "manifest.json";
  fs::remove(manifest);
  ASSERT_EQ(::mkfifo(manifest.c_str(), 0644), 0) << std::strerror(errno);
  expect_quick_refusal(manifest, "not a regular file", [&] { OracleCache::open(c.string()); });
  expect_quick_refusal(manifest, "not a regular file", [&] { write_oracle_cache(c.string(), f.cfg, f.images, f.oracle, f.opt); });
}

TEST(OracleCacheSafety, ManifestShardFileOutsideTheCacheFolderIsRefused) {
  const fs::path dir = fresh_dir();
  Fixture f(dir);
  const fs::path c = dir / "c";
  write_oracle_cache(c.string(), f.cfg, f.images, f.oracle, f.opt);
  const nlohmann::json good = read_manifest(c);
  for (const std::string bad : {"../../../../etc/passwd", "/etc/passwd", "sub/shard-00000.bin", "..", ""}) {
    nlohmann::json m = good;
    m["shards"][0]["file"] = bad;
    write_manifest(c, m);
    const std::string why = cache_error_of([&] { OracleCache::open(c.string()); });
    expect_has(why, (c / "manifest.json").string());
    expect_has(why, "'" + bad + "'");
    expect_has(why, "plain file name");
  }
}

TEST(OracleCacheSafety, MalformedManifestFieldsAreNamed) {
  const fs::path dir = fresh_dir();
  Fixture f(dir);
  const std::string full = (dir / "full").string();
  const fs::path c = dir / "c";
  write_oracle_cache(full, f.cfg, f.images, f.oracle, f.opt);
  write_oracle_cache(c.string(), f.cfg, f.images, f.oracle, f.opt);
  const nlohmann::json good = read_manifest(c);
  nlohmann::json m = good;
  m["fingerprint"] = "xyz";
  write_manifest(c, m);
  std::string why = cache_error_of([&] { OracleCache::open(c.string()); });
  expect_has(why, "manifest.json");
  expect_has(why, "fingerprint");
  expect_has(why, "'xyz'");
  // The writer treats a manifest it cannot use as lost: it verifies the
  // shards one by one, keeps them, and writes a good manifest again.
  m = good;
  m["shards"] = {1, 2, 3, 4};
  m["fingerprint"] = 5;
  write_manifest(c, m);
  CacheWriteReport rep;
  EXPECT_NO_THROW(rep = write_oracle_cache(c.string(), f.cfg, f.images, f.oracle, f.opt));
  EXPECT_EQ(rep.computed, 0);
  expect_identical_dirs(full, c);
}

}  // namespace
}  // namespace auxft::oracle
