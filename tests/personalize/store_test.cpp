// Prototype store: enrolment, atomic save, validated load.
#include "personalize/store.h"

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <climits>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <thread>

#include "tests/support/temp_dirs.h"

namespace auxft::personalize {
namespace {

std::string temp_path(const std::string& name) {
  return (auxft::testing::process_temp_dir("auxft_store") / ("pers_store_" + name)).string();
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

std::string read_all(const std::string& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// A dim-2 store holding one instance 'a' with the given fine id and count.
std::string one_instance_store(const std::string& fine, const std::string& count) {
  return R"({"format": "auxft-prototypes-1", "model_sha256": "", "features": "auxft", "pool": "mean", "dim": 2, )"
         R"("instances": [{"name": "a", "fine": )" + fine + R"(, "coarse": 1, "count": )" + count +
         R"(, "mean": [1, 2]}]})";
}

void expect_store_error(const std::function<void()>& f, const std::vector<std::string>& parts) {
  try {
    f();
    ADD_FAILURE() << "no StoreError";
  } catch (const StoreError& e) {
    for (const std::string& part : parts) EXPECT_NE(std::string(e.what()).find(part), std::string::npos) << e.what();
  }
}

// `personalize enroll` run N times at once on one store: every process's
// vectors must survive (the read-modify-write once lost all but one).
TEST(Store, ConcurrentEnrollsKeepEveryUpdate) {
  constexpr int kChildren = 8, kRounds = 3;
  for (int round = 0; round < kRounds; ++round) {
    const std::string p = temp_path("concurrent" + std::to_string(round) + ".json");
    std::filesystem::remove(p);
    int go[2];
    ASSERT_EQ(::pipe(go), 0);
    std::vector<pid_t> children;
    for (int c = 0; c < kChildren; ++c) {
      const pid_t pid = ::fork();
      ASSERT_GE(pid, 0);
      if (pid == 0) {
        ::close(go[1]);
        char byte;
        (void)!::read(go[0], &byte, 1);  // EOF when the parent closes its end: all start together
        int rc = 0;
        try {
          update_store(p, [c](PrototypeStore& s) {
            s.enroll("shared", 1, "c1", {static_cast<float>(c), 1.0f});
            s.enroll("child" + std::to_string(c), 2, "c2", {static_cast<float>(c), 0.0f});
            // The enroll command computes features here: a window of tens of ms.
            std::this_thread::sleep_for(std::chrono::milliseconds(20));
          });
        } catch (...) {
          rc = 1;
        }
        ::_exit(rc);
      }
      children.push_back(pid);
    }
    ::close(go[0]);
    ::close(go[1]);
    for (pid_t pid : children) {
      int status = 0;
      ASSERT_EQ(::waitpid(pid, &status, 0), pid);
      EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << "round " << round;
    }
    const PrototypeStore s = PrototypeStore::load(p);
    ASSERT_EQ(s.instances.size(), static_cast<size_t>(kChildren + 1)) << "round " << round;
    std::set<std::string> names;
    std::set<int> fines;
    for (const StoreInstance& i : s.instances) {
      names.insert(i.name);
      fines.insert(i.fine);
      if (i.name == "shared") {
        EXPECT_EQ(i.count, kChildren);
        EXPECT_NEAR(i.mean[0], (kChildren - 1) / 2.0, 1e-5);  // the mean of 0..7, in any order
      } else {
        EXPECT_EQ(i.count, 1) << i.name;
      }
    }
    for (int c = 0; c < kChildren; ++c) EXPECT_TRUE(names.count("child" + std::to_string(c))) << c;
    EXPECT_EQ(fines.size(), static_cast<size_t>(kChildren + 1));
    EXPECT_EQ(*fines.rbegin(), kChildren);  // fine ids 0..8, none skipped or repeated
  }
}

// count 2^63-1 + one enroll once wrote a negative count (a store that no
// longer loads). Now the store is refused, named, and left as it was.
TEST(Store, CountOverflowIsRefusedAndTheStoreIsLeftUnchanged) {
  const std::string p = temp_path("count_max.json");
  std::ofstream(p) << one_instance_store("0", "9223372036854775807");
  const std::string before = read_all(p);
  auto enroll_a = [&] { update_store(p, [](PrototypeStore& s) { s.enroll("a", 1, "", {1, 2}); }); };
  expect_store_error(enroll_a, {p, "instance 'a'", "count 9223372036854775807"});
  EXPECT_EQ(read_all(p), before);

  // At the documented bound the store loads, and one more vector is refused.
  std::ofstream(p) << one_instance_store("0", std::to_string(PrototypeStore::kMaxCount));
  const std::string at_limit = read_all(p);
  EXPECT_EQ(PrototypeStore::load(p).instances.at(0).count, PrototypeStore::kMaxCount);
  expect_store_error(enroll_a, {p, "enroll 'a'", "count " + std::to_string(PrototypeStore::kMaxCount)});
  EXPECT_EQ(read_all(p), at_limit);

  for (const char* count : {"9223372036854775808", "-1", "1.5", "\"3\""}) {
    std::ofstream(p) << one_instance_store("0", count);
    expect_store_error([&] { PrototypeStore::load(p); }, {p, "instance 'a'", "count"});
  }
}

// fine 2^31-1: the next fine id (fine + 1) overflowed int.
TEST(Store, FineIdsOutOfRangeAreRefused) {
  const std::string p = temp_path("fine_max.json");
  for (const char* fine : {"2147483647", "2147483648", "-1", "1048576", "0.5"}) {
    std::ofstream(p) << one_instance_store(fine, "1");
    expect_store_error([&] { PrototypeStore::load(p); }, {p, "instance 'a'", std::string("fine id ") + fine});
  }
  std::ofstream(p) << one_instance_store(std::to_string(PrototypeStore::kMaxFine - 1), "1");
  PrototypeStore full = PrototypeStore::load(p);
  expect_store_error([&] { full.enroll("b", 1, "", {1, 2}); }, {"enroll 'b'", "no fine id left"});
  EXPECT_EQ(full.instances.size(), 1u);

  PrototypeStore built;  // made in memory, not loaded: enroll checks too
  built.dim = 2;
  built.instances.push_back({.name = "a", .fine = INT_MAX, .coarse = 1, .coarse_name = "", .count = 1, .enrolled = "",
                             .updated = "", .mean = {1, 2}});
  expect_store_error([&] { built.enroll("b", 1, "", {1, 2}); }, {"enroll 'b'", "no fine id left", "2147483648"});
  EXPECT_EQ(built.instances.size(), 1u);
}

// A store of `dim` and the given instances (JSON objects, joined).
std::string store_with(const std::string& dim, const std::string& instances) {
  return R"({"format": "auxft-prototypes-1", "model_sha256": "", "features": "auxft", "pool": "mean", "dim": )" + dim +
         R"(, "instances": [)" + instances + "]}";
}
std::string instance(const std::string& name_json, int fine, const std::string& mean = "[1, 2]") {
  return R"({"name": )" + name_json + R"(, "fine": )" + std::to_string(fine) + R"(, "coarse": 1, "count": 1, "mean": )" +
         mean + "}";
}

// Issue 15: every size the store file sets is bounded, and the error names
// the file, the instance's index and the bad value.
TEST(Store, LoadBoundsDimNamesAndVectors) {
  const std::string p = temp_path("bounds.json");
  const std::string a = instance(R"("a")", 0);
  struct Bad {
    std::string text;
    std::vector<std::string> parts;
  };
  const std::vector<Bad> cases = {
      {store_with("70000", a), {"dim 70000 is not in [1, 65536]"}},
      {store_with("0", a), {"dim 0 is not in [1, 65536]"}},
      {store_with("-3", ""), {"dim -3 is not in [0, 65536]"}},
      {store_with("2.5", a), {"dim 2.5 is not an integer"}},
      {store_with("2", a + ", " + instance(R"("b")", 1, "[1, 2, 3]")), {"instance 'b' (instances[1]): vector of length 3, dim is 2"}},
      {store_with("2", instance(R"("b")", 1, "[1, 1e300]")), {"instance 'b' (instances[0]): non-finite values (mean[1] 1e+300)"}},
      {store_with("2", instance(R"("b")", 1, R"([1, "2"])")), {"instances[0]", "mean[1] \"2\""}},
      {store_with("2", instance(R"("b")", 1, "{}")), {"instances[0]", "vector of length object"}},
      {store_with("2", a + ", " + instance(R"("evil\u001b[31m")", 1)),
       {"instances[1]: instance name 'evil\\x1b[31m' holds the control character 0x1b"}},
      {store_with("2", instance(R"("tab\there")", 0)), {"instances[0]", "control character 0x09"}},
      {store_with("2", instance("\"" + std::string(257, 'n') + "\"", 0)),
       {"instances[0]: instance name of 257 bytes, at most 256 are allowed"}},
      {store_with("2", instance("17", 0)), {"instances[0]: no name string"}},
      {store_with("2", a + ", " + instance(R"("a")", 1)), {"instance 'a' (instances[1]) appears twice"}},
      {R"({"format": "auxft-prototypes-1", "model_sha256": "", "features": "auxft", "pool": "mean", "dim": 2, "instances": 5})",
       {"instances: expected an array, got number"}},
  };
  for (const Bad& bad : cases) {
    SCOPED_TRACE(bad.text.substr(0, 200));
    write(p, bad.text);
    std::vector<std::string> parts = bad.parts;
    parts.push_back(p + ": ");
    expect_store_error([&] { PrototypeStore::load(p); }, parts);
  }
  // At the bounds it loads: a 256-byte name, dim 65536, an empty store of dim 0.
  std::string wide = "[";
  for (int d = 0; d < PrototypeStore::kMaxDim; ++d) wide += d ? ", 0.5" : "0.5";
  write(p, store_with("65536", instance("\"" + std::string(256, 'n') + "\"", 0, wide + "]")));
  const PrototypeStore ok = PrototypeStore::load(p);
  EXPECT_EQ(ok.instances.at(0).name.size(), 256u);
  EXPECT_EQ(ok.instances.at(0).mean.size(), 65536u);
  write(p, store_with("0", ""));
  EXPECT_EQ(PrototypeStore::load(p).dim, 0);
}

TEST(Store, LoadRefusesTooManyInstancesAndTooLargeFiles) {
  const std::string p = temp_path("many.json");
  // kMaxFine + 1 instances: refused by the count, before any is looked at
  // (so they need not be valid objects; 2 MB of JSON).
  std::string list = "0";
  for (int i = 0; i < PrototypeStore::kMaxFine; ++i) list += ",0";
  write(p, store_with("1", list));
  expect_store_error([&] { PrototypeStore::load(p); }, {p + ": 1048577 instances, at most 1048576 are allowed"});
  // Larger than 256 MiB: refused from its size, before it is read or parsed.
  std::filesystem::resize_file(p, PrototypeStore::kMaxStoreBytes + 1);
  expect_store_error([&] { PrototypeStore::load(p); },
                     {p + ": 268435457 bytes, larger than the limit of a prototype store (268435456 bytes)"});
  std::filesystem::remove(p);
  std::filesystem::create_directories(p);
  expect_store_error([&] { PrototypeStore::load(p); }, {p + ": not a regular file"});
  std::filesystem::remove(p);
}

TEST(Store, EnrollAndRenameRefuseNamesTheLoaderWouldRefuse) {
  PrototypeStore s;
  expect_store_error([&] { s.enroll("bad\nname", 1, "", {1, 2}); }, {"enroll: instance name 'bad\\x0aname'", "0x0a"});
  expect_store_error([&] { s.enroll(std::string(300, 'x'), 1, "", {1, 2}); }, {"instance name of 300 bytes"});
  expect_store_error([&] { s.enroll("wide", 1, "", std::vector<float>(65537, 1.0f)); },
                     {"enroll 'wide': vector of length 65537, at most 65536"});
  EXPECT_TRUE(s.instances.empty());
  EXPECT_EQ(s.dim, 0);
  s.enroll("ok", 1, "", {1, 2});
  expect_store_error([&] { s.rename("ok", "bell\a"); }, {"rename 'ok': instance name 'bell\\x07'"});
  expect_store_error([&] { s.rename("ok", ""); }, {"rename 'ok': empty instance name"});
  EXPECT_EQ(s.instances.at(0).name, "ok");
}

TEST(Store, UpdateStoreCreatesTheStoreAndWritesNothingWhenTheUpdateThrows) {
  const std::string p = temp_path("update/new.json");
  std::filesystem::remove_all(std::filesystem::path(p).parent_path());
  const PrototypeStore s = update_store(p, [](PrototypeStore& st) { st.enroll("x", 4, "cup", {1, 2, 3}); });
  EXPECT_EQ(s.instances.at(0).name, "x");
  EXPECT_EQ(PrototypeStore::load(p).instances.at(0).mean, (std::vector<float>{1, 2, 3}));
  const std::string before = read_all(p);
  expect_store_error([&] { update_store(p, [](PrototypeStore& st) { st.enroll("y", 4, "cup", {1, 2}); }); },
                     {p + ": enroll 'y': vector of length 2"});
  EXPECT_EQ(read_all(p), before);
}

// Issue 15: an instance's coarse_name is printed and drawn like its name:
// the same bounds (at most 256 bytes, no control byte) on load and on enroll;
// empty is allowed (a model without class names).
TEST(Store, CoarseNameHasTheBoundsOfNames) {
  const std::string p = temp_path("coarse.json");
  auto with_coarse = [](const std::string& coarse_json) {
    return store_with("2", R"({"name": "mug", "fine": 0, "coarse": 1, "coarse_name": )" + coarse_json +
                               R"(, "count": 1, "mean": [1, 2]})");
  };
  write(p, with_coarse(R"("cup\u001b[31m")"));
  expect_store_error(
      [&] { PrototypeStore::load(p); },
      {p + ": ", "instance 'mug' (instances[0]): coarse name 'cup\\x1b[31m' holds the control character 0x1b"});
  write(p, with_coarse(R"("two\nlines")"));
  expect_store_error([&] { PrototypeStore::load(p); }, {"coarse name 'two\\x0alines' holds the control character 0x0a"});
  write(p, with_coarse("\"" + std::string(257, 'c') + "\""));
  expect_store_error([&] { PrototypeStore::load(p); },
                     {"instance 'mug' (instances[0]): coarse name of 257 bytes, at most 256 are allowed"});
  write(p, with_coarse("\"" + std::string(256, 'c') + "\""));
  EXPECT_EQ(PrototypeStore::load(p).instances.at(0).coarse_name.size(), 256u);
  write(p, with_coarse(R"("")"));
  EXPECT_EQ(PrototypeStore::load(p).instances.at(0).coarse_name, "");
  PrototypeStore s;
  expect_store_error([&] { s.enroll("mug", 1, "cup\x1b[2J", {1, 2}); },
                     {"enroll 'mug': coarse name 'cup\\x1b[2J' holds the control character 0x1b"});
  EXPECT_TRUE(s.instances.empty());
  s.enroll("mug", 1, "cup", {1, 2});
  EXPECT_EQ(s.instances.at(0).coarse_name, "cup");
}

}  // namespace
}  // namespace auxft::personalize
