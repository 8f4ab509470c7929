// DataLoader: letterbox geometry, flip consistency (image, boxes, oracle
// target), determinism for a seed whatever the workers, skipped images.
#include "data/loader.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>

#include "tests/support/data_test_util.h"

namespace auxft::data {
namespace {

using testing::fresh_dir;
using testing::numbered;
using testing::truncate_file;
using testing::write_text;

const ScanOptions kQuiet{LabelOptions{}, false, true, "t", {}};

// A PNG with a white rectangle [x0,x1) x [y0,y1) on a dark background, and
// its label.
void write_marked(const fs::path& root, const std::string& stem, int w, int h, cv::Rect r, int cls = 0) {
  cv::Mat m(h, w, CV_8UC3, cv::Scalar(30, 60, 90));
  cv::rectangle(m, r, cv::Scalar(255, 255, 255), cv::FILLED);
  fs::create_directories(root / "images");
  ASSERT_TRUE(cv::imwrite((root / "images" / (stem + ".png")).string(), m));
  char buf[128];
  std::snprintf(buf, sizeof buf, "%d %.9f %.9f %.9f %.9f\n", cls, (r.x + r.width / 2.0) / w, (r.y + r.height / 2.0) / h,
                r.width / double(w), r.height / double(h));
  write_text(root / "labels" / (stem + ".txt"), buf);
}

std::shared_ptr<const YoloDataset> scan(const fs::path& root) {
  return std::make_shared<const YoloDataset>(YoloDataset::scan({root / "images"}, {"a", "b", "c"}, kQuiet));
}

// Channel c (RGB) of pixel (x, y) of batch row b.
float px(const Batch& b, int64_t row, int c, int y, int x) {
  const int64_t S = b.images.size(2);
  return b.images.data<float>()[((row * 3 + c) * S + y) * S + x];
}

TEST(Loader, LetterboxGeometryMatchesUltralytics) {
  const auto root = fresh_dir();
  write_marked(root, "wide", 100, 51, cv::Rect(25, 13, 50, 25));
  LoaderOptions o;
  o.imgsz = 64, o.batch_size = 1, o.workers = 0;
  DataLoader dl(scan(root), o);
  Batch b;
  ASSERT_TRUE(dl.next(b));
  const Letterbox& lb = b.info[0].letterbox;
  EXPECT_EQ(lb.orig_w, 100);
  EXPECT_EQ(lb.orig_h, 51);
  EXPECT_EQ(lb.resized_w, 64);
  EXPECT_EQ(lb.resized_h, 33);  // ceil(51 * 0.64)
  EXPECT_EQ(lb.top, 15);        // dh/2 = 15.5: round(15.4) top, round(15.6) bottom
  EXPECT_EQ(lb.left, 0);
  EXPECT_DOUBLE_EQ(lb.pad_y, 15.5);
  EXPECT_FLOAT_EQ(px(b, 0, 0, 14, 30), 114.0f / 255.0f);  // padding rows
  EXPECT_FLOAT_EQ(px(b, 0, 1, 63, 30), 114.0f / 255.0f);
  EXPECT_NE(px(b, 0, 1, 15, 2), 114.0f / 255.0f);
  EXPECT_FLOAT_EQ(px(b, 0, 0, 16, 2), 90.0f / 255.0f);  // RGB order: R = the BGR image's third channel
  EXPECT_FLOAT_EQ(px(b, 0, 2, 16, 2), 30.0f / 255.0f);
  ASSERT_EQ(b.boxes.size(), 1u);
  // Shifted by the unrounded pad 15.5 and scaled to the 64 canvas.
  EXPECT_NEAR(b.boxes[0].cy, ((13 + 12.5) / 51.0 * 33 + 15.5) / 64.0, 1e-6);
  EXPECT_NEAR(b.boxes[0].h, 25 / 51.0 * 33 / 64.0, 1e-6);
  EXPECT_NEAR(b.boxes[0].cx, 0.5, 1e-6);
  EXPECT_FALSE(dl.next(b));
}

TEST(Loader, FlipMirrorsImageBoxesAndOracleTarget) {
  const auto root = fresh_dir();
  write_marked(root, "m", 64, 64, cv::Rect(8, 16, 16, 24), 2);
  LoaderOptions o;
  o.imgsz = 64, o.batch_size = 1, o.workers = 0;
  o.augment.enabled = true;
  o.augment.hsv_h = o.augment.hsv_s = o.augment.hsv_v = 0;
  o.augment.fliplr = 1.0;  // always
  auto oracle = [](int64_t, const Sample&, bool flipped) {  // a hook that mirrors its map as the cache's does
    Tensor t = Tensor::empty({2, 3, 4});
    for (int64_t i = 0; i < 24; ++i) t.data<float>()[i] = static_cast<float>(100 * (i / 12) + 10 * (i / 4 % 3) + i % 4);
    return flipped ? hflip_target(t) : t;
  };
  DataLoader dl(scan(root), o, oracle);
  Batch b;
  ASSERT_TRUE(dl.next(b));
  EXPECT_TRUE(b.info[0].flipped);
  ASSERT_EQ(b.boxes.size(), 1u);
  EXPECT_EQ(b.boxes[0].cls, 2);
  EXPECT_NEAR(b.boxes[0].cx, 1.0 - 16.0 / 64, 1e-6);  // cx -> 1 - cx
  EXPECT_NEAR(b.boxes[0].cy, 28.0 / 64, 1e-6);
  EXPECT_FLOAT_EQ(px(b, 0, 0, 20, 63 - 10), 1.0f);     // the marker moved to the mirrored columns
  EXPECT_FLOAT_EQ(px(b, 0, 0, 20, 10), 90.0f / 255.0f);
  ASSERT_EQ(b.oracle.shape(), (Shape{1, 2, 3, 4}));
  for (int c = 0; c < 2; ++c)
    for (int y = 0; y < 3; ++y)
      for (int x = 0; x < 4; ++x)
        EXPECT_EQ(b.oracle.data<float>()[(c * 3 + y) * 4 + x], 100 * c + 10 * y + (3 - x)) << c << y << x;

  o.augment.fliplr = 0.0;  // never: the image as is
  DataLoader plain(scan(root), o, oracle);
  ASSERT_TRUE(plain.next(b));
  EXPECT_FALSE(b.info[0].flipped);
  EXPECT_NEAR(b.boxes[0].cx, 16.0 / 64, 1e-6);
  EXPECT_FLOAT_EQ(px(b, 0, 0, 20, 10), 1.0f);
  EXPECT_EQ(b.oracle.data<float>()[1], 1.0f);
}

// With p = 0.5 every image's flag, boxes and pixels must agree.
TEST(Loader, RandomFlipsStayConsistentPerImage) {
  const auto root = fresh_dir();
  for (int i = 0; i < 12; ++i) write_marked(root, numbered("i", i), 64, 64, cv::Rect(4 + i, 10, 10, 20));
  LoaderOptions o;
  o.imgsz = 64, o.batch_size = 5, o.workers = 2, o.seed = 11;
  o.augment.enabled = true;
  o.augment.hsv_h = o.augment.hsv_s = o.augment.hsv_v = 0;
  DataLoader dl(scan(root), o);
  int flipped = 0, total = 0;
  Batch b;
  while (dl.next(b)) {
    for (const BatchBox& box : b.boxes) {
      const ImageInfo& info = b.info[static_cast<size_t>(box.batch_index)];
      const int i = std::stoi(fs::path(info.path).stem().string().substr(1));
      const double cx = (4 + i + 5) / 64.0;
      EXPECT_NEAR(box.cx, info.flipped ? 1 - cx : cx, 1e-6) << info.path;
      const int col = static_cast<int>(std::lround(box.cx * 64));  // the marker's centre column
      EXPECT_FLOAT_EQ(px(b, box.batch_index, 1, 20, col), 1.0f) << info.path;
      flipped += info.flipped;
      ++total;
    }
  }
  EXPECT_EQ(total, 12);
  EXPECT_GT(flipped, 0);
  EXPECT_LT(flipped, 12);
}

std::vector<std::vector<float>> run_epoch(const std::shared_ptr<const YoloDataset>& ds, LoaderOptions o,
                                          int64_t epoch, std::vector<std::string>* paths = nullptr) {
  DataLoader dl(ds, o);
  dl.start_epoch(epoch);
  std::vector<std::vector<float>> out;
  Batch b;
  while (dl.next(b)) {
    std::vector<float> v(b.images.data<float>(), b.images.data<float>() + b.images.numel());
    for (const auto& box : b.boxes) v.insert(v.end(), {float(box.batch_index), float(box.cls), box.cx, box.cy, box.w, box.h});
    out.push_back(std::move(v));
    if (paths)
      for (const auto& i : b.info) paths->push_back(i.path);
  }
  return out;
}

TEST(Loader, DeterministicForASeedWhateverTheWorkers) {
  const auto root = fresh_dir();
  for (int i = 0; i < 9; ++i) write_marked(root, numbered("s", i), 40 + 4 * i, 48, cv::Rect(2 * i, 5, 12, 14), i % 3);
  const auto ds = scan(root);
  LoaderOptions o;
  o.imgsz = 48, o.batch_size = 4, o.shuffle = true, o.seed = 5;
  o.augment.enabled = true;  // HSV jitter + flips
  o.workers = 0;
  std::vector<std::string> order0;
  const auto ref = run_epoch(ds, o, 1, &order0);
  ASSERT_EQ(ref.size(), 3u);  // 4 + 4 + 1
  for (int workers : {1, 2, 3}) {
    for (int prefetch : {1, 4}) {
      o.workers = workers, o.prefetch = prefetch;
      EXPECT_EQ(run_epoch(ds, o, 1), ref) << workers << " workers, prefetch " << prefetch;
    }
  }
  std::vector<std::string> order2;
  EXPECT_NE(run_epoch(ds, o, 2, &order2), ref);  // another epoch: another order and draws
  EXPECT_NE(order2, order0);
  o.seed = 6;
  EXPECT_NE(run_epoch(ds, o, 1), ref);
  // Restarting an epoch mid-way gives the epoch again from its start.
  o.seed = 5;
  DataLoader dl(ds, o);
  dl.start_epoch(1);
  Batch b;
  ASSERT_TRUE(dl.next(b));
  dl.start_epoch(1);
  std::vector<std::vector<float>> again;
  while (dl.next(b)) {
    std::vector<float> v(b.images.data<float>(), b.images.data<float>() + b.images.numel());
    for (const auto& box : b.boxes) v.insert(v.end(), {float(box.batch_index), float(box.cls), box.cx, box.cy, box.w, box.h});
    again.push_back(std::move(v));
  }
  EXPECT_EQ(again, ref);
}

TEST(Loader, TruncatedImageIsReportedAndLeftOutOfItsBatch) {
  const auto root = fresh_dir();
  for (int i = 0; i < 4; ++i) testing::write_image(root / "images" / (numbered("j", i) + ".jpg"), 32, 32);
  truncate_file(root / "images/j1.jpg", 200);
  LoaderOptions o;
  o.imgsz = 32, o.batch_size = 3, o.workers = 2;
  DataLoader dl(scan(root), o);
  std::vector<int64_t> sizes;
  Batch b;
  while (dl.next(b)) sizes.push_back(b.size());
  EXPECT_EQ(sizes, (std::vector<int64_t>{2, 1}));
  ASSERT_EQ(dl.skipped().size(), 1u);
  EXPECT_NE(dl.skipped()[0].find("j1.jpg: truncated JPEG"), std::string::npos) << dl.skipped()[0];
}

TEST(Loader, SubsetDropLastAndBatchCount) {
  const auto root = fresh_dir();
  for (int i = 0; i < 5; ++i) write_marked(root, numbered("k", i), 16, 16, cv::Rect(2, 2, 4, 4));
  LoaderOptions o;
  o.imgsz = 16, o.batch_size = 2, o.workers = 1;
  o.indices = {4, 0, 2};
  DataLoader dl(scan(root), o);
  EXPECT_EQ(dl.batches_per_epoch(), 2);
  std::vector<int64_t> seen;
  Batch b;
  while (dl.next(b))
    for (const auto& i : b.info) seen.push_back(i.index);
  EXPECT_EQ(seen, (std::vector<int64_t>{4, 0, 2}));  // no shuffle: the given order
  o.drop_last = true;
  DataLoader dl2(scan(root), o);
  EXPECT_EQ(dl2.batches_per_epoch(), 1);
  o.indices = {7};
  EXPECT_THROW(DataLoader(scan(root), o), std::invalid_argument);
}

TEST(Transforms, HsvJitterScalesValueOfGreyAndIsSeeded) {
  cv::Mat grey(4, 4, CV_8UC3, cv::Scalar(100, 100, 100));
  Generator g(3), g_copy(3);
  cv::Mat a = grey.clone();
  hsv_jitter(a, 0.0, 0.0, 0.4, g);
  g_copy.uniform();  // the h and s gains are drawn first
  g_copy.uniform();
  const double rv = g_copy.uniform(-1, 1) * 0.4 + 1;
  const int expect = std::min(255, static_cast<int>(100 * rv));
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(a.at<cv::Vec3b>(1, 1)[k], expect, 1);
  cv::Mat b = grey.clone();
  Generator g2(3);
  hsv_jitter(b, 0.0, 0.0, 0.4, g2);
  EXPECT_EQ(cv::countNonZero(cv::Mat(a != b).reshape(1)), 0);
  cv::Mat c = grey.clone();
  hsv_jitter(c, 0, 0, 0, g2);  // all gains zero: untouched
  EXPECT_EQ(cv::countNonZero(cv::Mat(c != grey).reshape(1)), 0);
}

}  // namespace
}  // namespace auxft::data
