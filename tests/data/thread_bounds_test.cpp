// Library entry points that take a thread count: asked for 100000 threads
// (a typo of --threads / --workers) they reject or clamp to util::kMaxThreads
// instead of crashing libgomp or std::terminate-ing on a refused std::thread.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <mutex>
#include <thread>

#include "core/kernels/parallel.h"
#include "data/loader.h"
#include "datasets/synth.h"
#include "datasets/synth_util.h"
#include "tests/support/data_test_util.h"
#include "util/threads.h"
#include "tests/support/error_message.h"

namespace auxft::data {
namespace {

namespace fs = std::filesystem;
using testing::fresh_dir;

TEST(ThreadBounds, SetNumThreadsClampsToTheMax) {
  const int before = num_threads();
  set_num_threads(100000);
  const int got = num_threads();
  set_num_threads(before);
  ASSERT_EQ(got, util::kMaxThreads);  // checked before any parallel region runs with it
  set_num_threads(0);
  EXPECT_EQ(num_threads(), 1);
  set_num_threads(before);
}

TEST(ThreadBounds, DataLoaderRejectsTooManyWorkersWithoutStartingThem) {
  const auto root = fresh_dir();
  testing::write_image(root / "images" / "a.png", 16, 16);
  testing::write_text(root / "labels" / "a.txt", "");
  auto ds = std::make_shared<const YoloDataset>(
      YoloDataset::scan({root / "images"}, {"a"}, ScanOptions{LabelOptions{}, false, true, "t", {}}));
  LoaderOptions o;
  o.imgsz = 16, o.batch_size = 1;
  o.workers = 100000;
  EXPECT_EQ(auxft::testing::error_message<std::invalid_argument>([&] { DataLoader dl(ds, o); }),
            "DataLoader: workers 100000 is out of range: must be between 0 and 256");
  o.workers = -1;
  EXPECT_EQ(auxft::testing::error_message<std::invalid_argument>([&] { DataLoader dl(ds, o); }),
            "DataLoader: workers -1 is out of range: must be between 0 and 256");
  o.workers = util::kMaxThreads;  // the bound itself is fine
  DataLoader dl(ds, o);
  Batch b;
  ASSERT_TRUE(dl.next(b));
  EXPECT_EQ(b.size(), 1);
}

TEST(ThreadBounds, SynthRejectsTooManyThreads) {
  datasets::SynthOptions so;
  so.out = fresh_dir().string();
  so.quiet = true;
  so.train_images = 1, so.val_images = 0, so.test_images = 0;
  so.write_pod = false;
  so.threads = 100000;
  EXPECT_EQ(auxft::testing::error_message<std::invalid_argument>([&] { datasets::generate_synth(so); }),
            "synth: threads 100000 is out of range: must be between 0 and 256");
}

// Threads of this process now (entries of /proc/self/task).
int64_t live_threads() {
  int64_t n = 0;
  for (const auto& e : fs::directory_iterator("/proc/self/task")) n += e.is_directory() ? 1 : 0;
  return n;
}

TEST(ThreadBounds, SynthParallelItemsStartsNoMoreThreadsThanItems) {
  const int64_t before = live_threads();
  std::mutex mu;
  int64_t most = 0;
  std::atomic<int> runs{0};
  datasets::synth::parallel_items(3, 100000, [&](int64_t) {
    ++runs;
    std::lock_guard<std::mutex> lock(mu);
    most = std::max(most, live_threads());
  });
  EXPECT_EQ(runs.load(), 3);
  EXPECT_LE(most - before, 2);  // the caller works too: 2 helpers for 3 items
}

}  // namespace
}  // namespace auxft::data
