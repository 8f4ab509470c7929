// Prototype store: enrolment, atomic save, validated load.
#include "personalize/store.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>

namespace auxft::personalize {
namespace {

std::string temp_path(const std::string& name) {
  return (std::filesystem::path(::testing::TempDir()) / ("pers_store_" + name)).string();
}

TEST(Store, EnrollSaveLoadRoundTrip) {
  PrototypeStore s;
  s.features = "auxft";
  s.enroll("my mug", 3, "mug", {1, 2, 3});
  s.enroll("my mug", 3, "mug", {3, 2, 1});
  s.enroll("red bottle", 0, "bottle", {0, 0, 9});
  ASSERT_EQ(s.instances.size(), 2u);
  EXPECT_EQ(s.instances[0].fine, 0);
  EXPECT_EQ(s.instances[0].count, 2);
  EXPECT_FLOAT_EQ(s.instances[0].mean[0], 2.0f);
  EXPECT_EQ(s.instances[1].fine, 1);
  const std::string p = temp_path("roundtrip.json");
  s.save(p);
  // Atomic write: no temporary left next to it.
  for (const auto& e : std::filesystem::directory_iterator(std::filesystem::path(p).parent_path()))
    EXPECT_EQ(e.path().string().find("pers_store_roundtrip.json.tmp"), std::string::npos) << e.path();
  const PrototypeStore r = PrototypeStore::load(p);
  ASSERT_EQ(r.instances.size(), 2u);
  EXPECT_EQ(r.dim, 3);
  EXPECT_EQ(r.instances[1].name, "red bottle");
  EXPECT_EQ(r.instances[1].coarse, 0);
  EXPECT_EQ(r.instances[0].mean, s.instances[0].mean);
}

TEST(Store, FallbackPrototypesAreCountWeighted) {
  PrototypeStore s;
  s.enroll("a", 3, "", {2, 0});
  s.enroll("a", 3, "", {2, 0});
  s.enroll("b", 3, "", {0, 2});
  const auto p = s.prototypes(true);
  ASSERT_EQ(p.size(), 3u);
  EXPECT_EQ(p[0].fine, kNoFine);
  EXPECT_NEAR(p[0].mean[0], 4.0 / 3.0, 1e-6);  // same as the running centroid of the 3 vectors
  EXPECT_NEAR(p[0].mean[1], 2.0 / 3.0, 1e-6);
  EXPECT_EQ(s.prototypes(false).size(), 2u);
}

TEST(Store, EnrollRejectsBadVectors) {
  PrototypeStore s;
  s.enroll("a", 1, "", {1, 2});
  EXPECT_THROW(s.enroll("b", 1, "", {1, 2, 3}), StoreError);
  EXPECT_THROW(s.enroll("a", 2, "", {1, 2}), StoreError);  // same name, other coarse class
  EXPECT_THROW(s.enroll("c", 1, "", {1, NAN}), StoreError);
  EXPECT_THROW(s.enroll("", 1, "", {1, 2}), StoreError);
}

void write(const std::string& p, const std::string& text) { std::ofstream(p) << text; }

TEST(Store, LoadValidates) {
  const std::string p = temp_path("bad.json");
  const std::string head = R"({"format": "auxft-prototypes-1", "model_sha256": "", "features": "auxft", "pool": "mean", "dim": 2, "instances": )";
  write(p, "{not json");
  EXPECT_THROW(PrototypeStore::load(p), StoreError);
  write(p, R"({"format": "something-else"})");
  EXPECT_THROW(PrototypeStore::load(p), StoreError);
  write(p, head + R"([{"name": "a", "fine": 0, "coarse": 1, "count": 1, "mean": [1, 2, 3]}]})");
  try {
    PrototypeStore::load(p);
    FAIL() << "wrong length accepted";
  } catch (const StoreError& e) {
    EXPECT_NE(std::string(e.what()).find("instance 'a'"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find(p), std::string::npos) << e.what();
  }
  write(p, head + R"([{"name": "a", "fine": 0, "coarse": 1, "count": 1, "mean": [1, 2]},
                     {"name": "b", "fine": 0, "coarse": 1, "count": 1, "mean": [1, 2]}]})");
  EXPECT_THROW(PrototypeStore::load(p), StoreError);  // repeated fine id
  write(p, head + R"([{"name": "a", "fine": 0, "coarse": 1, "count": 0, "mean": [1, 2]}]})");
  EXPECT_THROW(PrototypeStore::load(p), StoreError);  // count < 1
  write(p, head + R"([{"name": "a", "fine": 0, "coarse": 1, "count": 1}]})");
  EXPECT_THROW(PrototypeStore::load(p), StoreError);  // missing mean
  write(p, head + R"([{"name": "a", "fine": 0, "coarse": 1, "count": 1, "mean": [1, 2]}]})");
  EXPECT_EQ(PrototypeStore::load(p).instances.size(), 1u);
  EXPECT_THROW(PrototypeStore::load(temp_path("missing.json")), StoreError);
}

}  // namespace
}  // namespace auxft::personalize
