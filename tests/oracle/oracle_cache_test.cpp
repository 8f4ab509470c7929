// The oracle feature cache: read-back, manifest and staleness, missing and
// failed entries, configuration changes, and interrupted runs (an exception
// from a hook, and a real SIGKILL of a child process) that resume to a cache
// byte-identical to an uninterrupted one. The built-in oracle at imgsz 56
// (a 4x4 grid) keeps it fast; the cache does not depend on the oracle.
#include <gtest/gtest.h>

#include <csignal>
#include <cstdlib>
#include <map>
#include <nlohmann/json.hpp>

#include "core/ops/ops.h"
#include "core/random.h"
#include "core/float16.h"
#include "oracle/oracle_cache.h"
#include "data/transforms.h"
#include "oracle_cache_fixture.h"
#include "oracle/oracle_builtin.h"

namespace auxft::oracle {
namespace {

using namespace testing;
using data::hflip_target;

TEST(OracleCache, PlanIsSortedUniqueWithStamps) {
  Fixture f(fresh_dir());
  ASSERT_EQ(f.images.size(), 11u);
  EXPECT_EQ(f.images[0].key, "images/train/t0.png");
  EXPECT_EQ(f.images.back().key, "images/val/v2.png");
  for (size_t i = 1; i < f.images.size(); ++i) EXPECT_LT(f.images[i - 1].key, f.images[i].key);
  EXPECT_GT(f.images[0].size, 0);
  EXPECT_GT(f.images[0].mtime_ns, 0);
  EXPECT_EQ(f.images[0].splits, std::vector<std::string>{"train"});
}

TEST(OracleCache, ReadBackEqualsComputedFeaturesInFloat16) {
  const fs::path dir = fresh_dir();
  Fixture f(dir);
  const CacheWriteReport rep = write_oracle_cache((dir / "cache").string(), f.cfg, f.images, f.oracle, f.opt);
  EXPECT_EQ(rep.computed, 11);
  EXPECT_EQ(rep.shards, 4);
  EXPECT_EQ(rep.failed, 0);
  const OracleCache cache = OracleCache::open((dir / "cache").string());
  EXPECT_TRUE(cache.complete());
  EXPECT_EQ(cache.size(), 11);
  EXPECT_EQ(cache.channels(), 384);
  EXPECT_EQ(cache.grid_h(), 4);
  const CacheImageLoader load = default_cache_loader(f.cfg);
  double max_rel = 0;
  for (const CacheImage& im : f.images) {
    const Tensor ref = f.oracle.compute(reshape(load(im), {1, 3, kImgsz, kImgsz}));
    const Tensor got = cache.get(im.path);
    ASSERT_EQ(got.shape(), (Shape{384, 4, 4}));
    const float* r = ref.data<float>();
    const float* g = got.data<float>();
    for (int64_t i = 0; i < got.numel(); ++i) {
      // Exactly the float16 rounding of the recomputed value, hence within 2^-11 relative.
      ASSERT_EQ(g[i], core::half_to_float(core::float_to_half(r[i]))) << im.key << " element " << i;
      if (std::abs(r[i]) > 6.2e-5f) max_rel = std::max(max_rel, std::abs(double(g[i]) - r[i]) / std::abs(r[i]));
    }
    // Flip: the mirrored map, equal to the loader's own target flip.
    const Tensor flipped = cache.get(im.path, true);
    EXPECT_EQ(flipped.to_vector(), hflip_target(got).to_vector());
    EXPECT_EQ(got.at({5, 2, 0}), flipped.at({5, 2, 3}));
    EXPECT_EQ(core::half_to_float(cache.raw(im.path)[16 * 7 + 5]), got.at({7, 1, 1}));
  }
  std::printf("  max relative float16 rounding error %.3e (bound 4.883e-04)\n", max_rel);
  EXPECT_LE(max_rel, 1.0 / 2048);
}

TEST(OracleCache, ManifestRecordsConfigurationAndSources) {
  const fs::path dir = fresh_dir();
  Fixture f(dir);
  write_oracle_cache((dir / "cache").string(), f.cfg, f.images, f.oracle, f.opt);
  const auto m = nlohmann::json::parse(read_text(dir / "cache/manifest.json"));
  EXPECT_EQ(m["format"], "auxft-oracle-cache");
  EXPECT_EQ(m["config"]["oracle"]["name"], "builtin");
  EXPECT_EQ(m["config"]["oracle"]["weights_hash"], f.oracle.info().weights_hash);
  EXPECT_EQ(m["config"]["oracle"]["normalisation"], "unit");
  EXPECT_EQ(m["config"]["imgsz"], kImgsz);
  EXPECT_EQ(m["config"]["letterbox"]["pad_value"], 114);
  EXPECT_EQ(m["config"]["letterbox"]["auto"], false);
  EXPECT_EQ(m["config"]["dtype"], "float16");
  ASSERT_EQ(m["entries"].size(), 11u);
  EXPECT_EQ(m["entries"][0]["key"], f.images[0].key);
  EXPECT_EQ(m["entries"][0]["size"], f.images[0].size);
  EXPECT_EQ(m["entries"][0]["mtime_ns"], f.images[0].mtime_ns);
  EXPECT_EQ(m["shards"].size(), 4u);
  EXPECT_EQ(m["complete"], true);
}

TEST(OracleCache, MissingEntryIsAnErrorNamingTheImage) {
  const fs::path dir = fresh_dir();
  Fixture f(dir, {"train"});  // val not cached
  write_oracle_cache((dir / "cache").string(), f.cfg, f.images, f.oracle, f.opt);
  const OracleCache cache = OracleCache::open((dir / "cache").string());
  const std::string val_image = (f.root / "images/val/v1.png").string();
  EXPECT_FALSE(cache.contains(val_image));
  try {
    cache.get(val_image);
    FAIL() << "no error";
  } catch (const CacheError& e) {
    EXPECT_NE(std::string(e.what()).find(val_image), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("no cached oracle features"), std::string::npos) << e.what();
  }
  EXPECT_THROW(OracleCache::open((dir / "nothing").string()), CacheError);
}

TEST(OracleCache, StaleEntryIsDetectedAndRecomputed) {
  const fs::path dir = fresh_dir();
  Fixture f(dir);
  const std::string cdir = (dir / "cache").string();
  write_oracle_cache(cdir, f.cfg, f.images, f.oracle, f.opt);
  const std::string changed = f.images[4].path;
  write_noise_image(changed, 50, 50, 999);  // other size and content
  {
    const OracleCache cache = OracleCache::open(cdir);
    EXPECT_EQ(cache.stale(), std::vector<std::string>{f.images[4].key});
    try {
      cache.get(changed);
      FAIL() << "no error";
    } catch (const CacheError& e) {
      EXPECT_NE(std::string(e.what()).find(changed), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("stale"), std::string::npos) << e.what();
    }
    EXPECT_NO_THROW(cache.get(changed, false, /*check_stale=*/false));
    EXPECT_NO_THROW(cache.get(f.images[0].path));
  }
  // Re-planning picks up the new stamp; only its shard (4 / 3 = 1) is redone.
  const auto images = plan_cache_images(f.yaml.string(), {"train", "val"});
  const CacheWriteReport rep = write_oracle_cache(cdir, f.cfg, images, f.oracle, f.opt);
  EXPECT_EQ(rep.shards_written, 1);
  EXPECT_EQ(rep.computed, 3);
  EXPECT_EQ(rep.reused, 8);
  const OracleCache cache = OracleCache::open(cdir);
  EXPECT_TRUE(cache.stale().empty());
  EXPECT_NO_THROW(cache.get(changed));
}

TEST(OracleCache, UnreadableImageIsAFailedEntry) {
  const fs::path dir = fresh_dir();
  Fixture f(dir);
  const std::string bad = (f.root / "images/val/v0.png").string();
  testing::truncate_file(bad, 60);
  const auto images = plan_cache_images(f.yaml.string(), {"train", "val"});
  const CacheWriteReport rep = write_oracle_cache((dir / "cache").string(), f.cfg, images, f.oracle, f.opt);
  EXPECT_EQ(rep.failed, 1);
  const OracleCache cache = OracleCache::open((dir / "cache").string());
  try {
    cache.get(bad);
    FAIL() << "no error";
  } catch (const CacheError& e) {
    EXPECT_NE(std::string(e.what()).find(bad), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("could not be read"), std::string::npos) << e.what();
  }
  EXPECT_NO_THROW(cache.get((f.root / "images/val/v1.png").string()));
  // Resuming keeps the failed entry (and its reason) without recomputing.
  const CacheWriteReport again = write_oracle_cache((dir / "cache").string(), f.cfg, images, f.oracle, f.opt);
  EXPECT_EQ(again.computed, 0);
  EXPECT_EQ(again.failed, 1);
}

TEST(OracleCache, OtherConfigurationIsRefusedUnlessOverwrite) {
  const fs::path dir = fresh_dir();
  Fixture f(dir);
  const std::string cdir = (dir / "cache").string();
  write_oracle_cache(cdir, f.cfg, f.images, f.oracle, f.opt);
  CacheConfig other = f.cfg;
  other.imgsz = 42;
  try {
    write_oracle_cache(cdir, other, f.images, f.oracle, f.opt);
    FAIL() << "no error";
  } catch (const CacheError& e) {
    EXPECT_NE(std::string(e.what()).find("another configuration"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("/imgsz"), std::string::npos) << e.what();
  }
  CacheWriteOptions opt = f.opt;
  opt.overwrite = true;
  EXPECT_EQ(write_oracle_cache(cdir, other, f.images, f.oracle, opt).computed, 11);
  const OracleCache cache = OracleCache::open(cdir);
  EXPECT_EQ(cache.grid_h(), 3);
  EXPECT_THROW(cache.check_compatible(f.oracle.info(), kImgsz), CacheError);
  EXPECT_NO_THROW(cache.check_compatible(f.oracle.info(), 42));
}

TEST(OracleCache, InterruptedRunResumesToAByteIdenticalCache) {
  const fs::path dir = fresh_dir();
  Fixture f(dir);
  const std::string full = (dir / "full").string(), cut = (dir / "cut").string();
  write_oracle_cache(full, f.cfg, f.images, f.oracle, f.opt);

  CacheWriteOptions crash = f.opt;
  crash.after_image = [](int64_t done) {
    if (done == 5) throw std::runtime_error("simulated crash");
  };
  EXPECT_THROW(write_oracle_cache(cut, f.cfg, f.images, f.oracle, crash), std::runtime_error);
  {
    // Shard 0 is complete and readable; shard 1 (images 3..5) is not written.
    const OracleCache partial = OracleCache::open(cut);
    EXPECT_FALSE(partial.complete());
    EXPECT_NO_THROW(partial.get(f.images[1].path));
    try {
      partial.get(f.images[3].path);
      FAIL() << "no error";
    } catch (const CacheError& e) {
      EXPECT_NE(std::string(e.what()).find("interrupted"), std::string::npos) << e.what();
    }
    EXPECT_FALSE(fs::exists(cut + "/shard-00001.bin"));  // only its temp file
  }
  const CacheWriteReport rep = write_oracle_cache(cut, f.cfg, f.images, f.oracle, f.opt);
  EXPECT_EQ(rep.reused, 3);
  EXPECT_EQ(rep.computed, 8);
  expect_identical_dirs(full, cut);
}

TEST(OracleCache, LostManifestKeepsVerifiedShardsAndRedoesCorruptOnes) {
  const fs::path dir = fresh_dir();
  Fixture f(dir);
  const std::string full = (dir / "full").string(), c = (dir / "c").string();
  write_oracle_cache(full, f.cfg, f.images, f.oracle, f.opt);
  write_oracle_cache(c, f.cfg, f.images, f.oracle, f.opt);
  // A crash between a shard's rename and the manifest update, and a flipped byte.
  fs::remove(c + "/manifest.json");
  {
    std::string s = read_text(c + "/shard-00002.bin");
    s[s.size() - 7] ^= 0x55;
    write_text(c + "/shard-00002.bin", s);
  }
  const CacheWriteReport rep = write_oracle_cache(c, f.cfg, f.images, f.oracle, f.opt);
  EXPECT_EQ(rep.shards_reused, 3);
  EXPECT_EQ(rep.shards_written, 1);
  expect_identical_dirs(full, c);
}

// Run by the next test in a child process (re-executing this binary), which
// it SIGKILLs after a few images: no unwinding, no destructors, as a real kill.
TEST(OracleCache, DISABLED_ChildWriterKilledMidRun) {
  const char* out = std::getenv("AUXFT_CACHE_CHILD_OUT");
  const char* ds = std::getenv("AUXFT_CACHE_CHILD_DS");
  ASSERT_TRUE(out && ds);
  std::string root;
  const auto images = plan_cache_images((fs::path(ds) / "data.yaml").string(), {"train", "val"}, &root);
  BuiltinOracle oracle;
  CacheWriteOptions opt = quiet_options();
  opt.data_yaml = (fs::path(ds) / "data.yaml").string();
  opt.data_root = root;
  opt.splits = {"train", "val"};
  opt.after_image = [](int64_t done) {
    if (done == 7) std::raise(SIGKILL);
  };
  write_oracle_cache(out, make_config(oracle), images, oracle, opt);
}

TEST(OracleCache, KilledProcessResumesToAByteIdenticalCache) {
  const fs::path dir = fresh_dir();
  Fixture f(dir);
  const std::string full = (dir / "full").string(), cut = (dir / "cut").string();
  write_oracle_cache(full, f.cfg, f.images, f.oracle, f.opt);
  ::setenv("AUXFT_CACHE_CHILD_OUT", cut.c_str(), 1);
  ::setenv("AUXFT_CACHE_CHILD_DS", f.root.c_str(), 1);
  const std::string cmd =
      "/proc/" + std::to_string(::getpid()) +
      "/exe --gtest_also_run_disabled_tests --gtest_filter=OracleCache.DISABLED_ChildWriterKilledMidRun"
      " >/dev/null 2>&1";
  const int status = std::system(cmd.c_str());
  ASSERT_NE(status, 0) << "the child should have been killed";
  EXPECT_TRUE(fs::exists(cut + "/shard-00001.bin"));   // images 0..5 done
  EXPECT_FALSE(fs::exists(cut + "/shard-00002.bin"));  // killed inside it
  EXPECT_FALSE(OracleCache::open(cut).complete());
  const CacheWriteReport rep = write_oracle_cache(cut, f.cfg, f.images, f.oracle, f.opt);
  EXPECT_EQ(rep.reused, 6);
  EXPECT_EQ(rep.computed, 5);
  expect_identical_dirs(full, cut);
}

TEST(ShapeErrors, hflip_target) {
  EXPECT_EQ(hflip_target(Tensor::from_vector({1, 2, 3, 4, 5, 6}, {1, 1, 2, 3})).to_vector(),
            (std::vector<double>{3, 2, 1, 6, 5, 4}));
  try {
    hflip_target(Tensor::zeros({4, 5}));
    FAIL() << "no throw";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("hflip_target"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("[4, 5]"), std::string::npos) << e.what();
  }
}

TEST(Float16, KnownValuesAndRoundTrip) {
  EXPECT_EQ(core::float_to_half(1.0f), 0x3C00);
  EXPECT_EQ(core::float_to_half(-2.0f), 0xC000);
  EXPECT_EQ(core::float_to_half(65504.0f), 0x7BFF);
  EXPECT_EQ(core::float_to_half(65519.0f), 0x7BFF);
  EXPECT_EQ(core::float_to_half(65520.0f), 0x7C00);                   // ties to even: inf
  EXPECT_EQ(core::float_to_half(1.0f + 1.0f / 2048), 0x3C00);        // tie, to even
  EXPECT_EQ(core::float_to_half(1.0f + 3.0f / 2048), 0x3C02);        // tie, to even (up)
  EXPECT_EQ(core::float_to_half(std::ldexp(1.0f, -24)), 0x0001);     // smallest subnormal
  EXPECT_EQ(core::float_to_half(std::ldexp(1.0f, -25)), 0x0000);     // tie, to even (0)
  EXPECT_EQ(core::float_to_half(std::ldexp(3.0f, -26)), 0x0001);
  EXPECT_EQ(core::float_to_half(-0.0f), 0x8000);
  EXPECT_EQ(core::float_to_half(std::nanf("")) & 0x7C00, 0x7C00);
  EXPECT_NE(core::float_to_half(std::nanf("")) & 0x03FF, 0);
  for (uint32_t h = 0; h < 65536; ++h) {
    if ((h & 0x7C00) == 0x7C00 && (h & 0x03FF)) continue;  // NaNs
    ASSERT_EQ(core::float_to_half(core::half_to_float(static_cast<uint16_t>(h))), h) << h;
  }
  // Against round-to-nearest-even done in double: the nearer of the two
  // neighbouring halves (ties: even mantissa).
  Generator g(5);
  for (int i = 0; i < 200000; ++i) {
    const float x = static_cast<float>(std::ldexp(g.uniform(-1, 1), static_cast<int>(g.randint(40)) - 26));
    const uint16_t h = core::float_to_half(x);
    const double v = core::half_to_float(h);
    const uint16_t up = static_cast<uint16_t>(h + 1), down = static_cast<uint16_t>((h & 0x7FFF) ? h - 1 : h ^ 0x8000);
    EXPECT_LE(std::abs(v - x), std::abs(double(core::half_to_float(up)) - x) + 0.0) << x;
    EXPECT_LE(std::abs(v - x), std::abs(double(core::half_to_float(down)) - x) + 0.0) << x;
  }
}

}  // namespace
}  // namespace auxft::oracle
