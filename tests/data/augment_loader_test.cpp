// The loader with the ultralytics geometric augmentations: every served box
// still frames its own image's pixels after mosaic + perspective + flip,
// determinism whatever the workers, bit-identity with the letterbox + HSV +
// flip loader when mosaic and perspective are off, and the option checks.
#include <gtest/gtest.h>

#include <cstring>
#include <set>

#include "data/image.h"
#include "data/loader.h"
#include "data/seeding.h"
#include "tests/support/data_test_util.h"

namespace auxft::data {
namespace {

using testing::fresh_dir;
using testing::numbered;
using testing::write_text;

const ScanOptions kQuiet{LabelOptions{}, false, true, "t", {}};

// Image i: a solid colour (BGR) that encodes i, with one full-image box of class i.
cv::Vec3b colour_of(int i) { return {static_cast<uint8_t>(40 * i + 20), static_cast<uint8_t>(200 - 30 * i), 128}; }

std::shared_ptr<const YoloDataset> solid_dataset(const fs::path& root, int n) {
  fs::create_directories(root / "images");
  for (int i = 0; i < n; ++i) {
    const cv::Vec3b c = colour_of(i);
    const cv::Mat m(32 + 6 * i, 56 - 4 * i, CV_8UC3, cv::Scalar(c[0], c[1], c[2]));
    EXPECT_TRUE(cv::imwrite((root / "images" / (numbered("c", i) + ".png")).string(), m));
    write_text(root / "labels" / (numbered("c", i) + ".txt"), std::to_string(i) + " 0.5 0.5 1 1\n");
  }
  return std::make_shared<const YoloDataset>(
      YoloDataset::scan({root / "images"}, {"0", "1", "2", "3", "4", "5"}, kQuiet));
}

// RGB in [0, 1] of batch row `row` at (x, y), as the BGR uint8 it came from.
cv::Vec3b pixel(const Batch& b, int64_t row, int x, int y) {
  const int64_t S = b.images.size(2);
  const float* p = b.images.data<float>() + row * 3 * S * S + y * S + x;
  auto u8 = [](float v) { return static_cast<uint8_t>(std::lround(v * 255)); };
  return {u8(p[2 * S * S]), u8(p[S * S]), u8(p[0])};
}

LoaderOptions geometric(double mosaic, bool perspective) {
  LoaderOptions o;
  o.imgsz = 48, o.batch_size = 4, o.shuffle = true, o.seed = 9, o.workers = 0;
  o.augment.enabled = true;
  o.augment.hsv = false;  // colours stay exact
  o.augment.mosaic = mosaic;
  o.augment.random_perspective = perspective;
  return o;
}

std::vector<std::vector<float>> epoch_values(const std::shared_ptr<const YoloDataset>& ds, const LoaderOptions& o) {
  DataLoader dl(ds, o);
  dl.start_epoch(3);
  std::vector<std::vector<float>> out;
  Batch b;
  while (dl.next(b)) {
    std::vector<float> v(b.images.data<float>(), b.images.data<float>() + b.images.numel());
    for (const auto& box : b.boxes) v.insert(v.end(), {float(box.batch_index), float(box.cls), box.cx, box.cy, box.w, box.h});
    out.push_back(std::move(v));
  }
  return out;
}

// The property a wrong offset, crop, warp or flip breaks: the centre pixel of
// every (not tiny) box and its corners have the colour of the image the box
// belongs to.
TEST(AugmentLoader, BoxesFrameTheirOwnImageAfterMosaicAndPerspective) {
  const auto ds = solid_dataset(fresh_dir(), 6);
  for (const auto& [mosaic, perspective] : {std::pair{1.0, true}, {1.0, false}, {0.5, true}, {0.0, true}}) {
    LoaderOptions o = geometric(mosaic, perspective);
    o.indices = {0, 2, 3, 5};  // partners come from this set only
    DataLoader dl(ds, o);
    int boxes_checked = 0, mosaics = 0, flips = 0;
    Batch b;
    for (int epoch = 0; epoch < 3; ++epoch) {
      dl.start_epoch(epoch);
      while (dl.next(b)) {
        ASSERT_EQ(b.images.shape(), (Shape{b.size(), 3, 48, 48}));
        for (const ImageInfo& info : b.info) {
          mosaics += info.mosaic, flips += info.flipped;
          EXPECT_EQ(info.warped, info.mosaic || perspective);
          EXPECT_EQ(info.mosaic_partners.size(), info.mosaic ? 3u : 0u);
          for (int64_t p : info.mosaic_partners) EXPECT_TRUE(p == 0 || p == 2 || p == 3 || p == 5) << p;
        }
        for (const BatchBox& box : b.boxes) {
          EXPECT_GE(box.cx - box.w / 2, -1e-5f);
          EXPECT_LE(box.cx + box.w / 2, 1 + 1e-5f);
          EXPECT_GE(box.cy - box.h / 2, -1e-5f);
          EXPECT_LE(box.cy + box.h / 2, 1 + 1e-5f);
          if (box.w * 48 < 8 || box.h * 48 < 8) continue;
          // The centre and points 2 px inside each corner (bilinear blurs the
          // edge by at most 1 px at scale >= 0.5).
          const float x1 = (box.cx - box.w / 2) * 48, y1 = (box.cy - box.h / 2) * 48;
          const float x2 = (box.cx + box.w / 2) * 48, y2 = (box.cy + box.h / 2) * 48;
          const float xs[] = {box.cx * 48, x1 + 2, x2 - 3, x1 + 2, x2 - 3};
          const float ys[] = {box.cy * 48, y1 + 2, y1 + 2, y2 - 3, y2 - 3};
          for (int k = 0; k < 5; ++k) {
            const int x = static_cast<int>(xs[k]), y = static_cast<int>(ys[k]);
            EXPECT_EQ(pixel(b, box.batch_index, x, y), colour_of(static_cast<int>(box.cls)))
                << "mosaic " << mosaic << " box of class " << box.cls << " at " << x << "," << y;
          }
          ++boxes_checked;
        }
      }
    }
    EXPECT_GE(boxes_checked, 12) << mosaic;  // at least one box per image
    EXPECT_GT(flips, 0);
    if (mosaic == 1.0) {
      EXPECT_EQ(mosaics, 12);
    } else if (mosaic == 0.5) {
      EXPECT_TRUE(mosaics > 0 && mosaics < 12) << mosaics;
    } else {
      EXPECT_EQ(mosaics, 0);
    }
  }
}

TEST(AugmentLoader, MosaicAndPerspectiveAreDeterministicWhateverTheWorkers) {
  const auto ds = solid_dataset(fresh_dir(), 6);
  LoaderOptions o = geometric(1.0, true);
  o.augment.hsv = true;
  o.augment.degrees = 5, o.augment.shear = 2, o.augment.perspective = 1e-4;
  const auto ref = epoch_values(ds, o);
  ASSERT_EQ(ref.size(), 2u);
  for (int workers : {1, 3}) {
    o.workers = workers;
    EXPECT_EQ(epoch_values(ds, o), ref) << workers << " workers";
  }
  o.seed = 10;
  EXPECT_NE(epoch_values(ds, o), ref);
}

// With mosaic 0 and random_perspective off the loader draws exactly what the
// letterbox + HSV + flip loader drew: rebuild its batches by hand.
TEST(AugmentLoader, OffMeansTheLetterboxHsvFlipBatchesBitForBit) {
  const auto ds = solid_dataset(fresh_dir(), 5);
  LoaderOptions o = geometric(0.0, false);
  o.augment.hsv = true;
  o.augment.degrees = 30, o.augment.scale = 0.9;  // inert while random_perspective is off
  o.batch_size = 5, o.shuffle = false;
  DataLoader dl(ds, o);
  dl.start_epoch(3);
  Batch b;
  ASSERT_TRUE(dl.next(b));
  ASSERT_EQ(b.size(), 5);
  int flips = 0;
  for (int64_t i = 0; i < 5; ++i) {
    const int64_t idx = b.info[static_cast<size_t>(i)].index;
    const Sample& s = (*ds)[static_cast<size_t>(idx)];
    Letterbox lb;
    cv::Mat canvas = letterbox_square(resize_long_side(read_image(s.image), 48, true), 48, lb);
    std::vector<Box> boxes = boxes_to_canvas(s.boxes, lb);
    Generator g(mix_seed(mix_seed(9, 3), static_cast<uint64_t>(idx)));
    hsv_jitter(canvas, 0.015, 0.7, 0.4, g);
    const bool flip = g.uniform() < 0.5;
    if (flip) {
      hflip_image(canvas);
      hflip_boxes(boxes);
    }
    flips += flip;
    EXPECT_EQ(b.info[static_cast<size_t>(i)].flipped, flip);
    EXPECT_FALSE(b.info[static_cast<size_t>(i)].warped);
    const Tensor want = image_to_tensor(canvas);
    EXPECT_EQ(std::memcmp(want.data<float>(), b.images.data<float>() + i * 3 * 48 * 48, sizeof(float) * 3 * 48 * 48), 0)
        << "row " << i;
    ASSERT_EQ(boxes.size(), 1u);
    const BatchBox& got = b.boxes[static_cast<size_t>(i)];
    EXPECT_EQ(got.cx, boxes[0].cx);
    EXPECT_EQ(got.cy, boxes[0].cy);
    EXPECT_EQ(got.w, boxes[0].w);
    EXPECT_EQ(got.h, boxes[0].h);
  }
  EXPECT_GT(flips, 0);
  EXPECT_LT(flips, 5);
}

std::string message_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "(no std::invalid_argument)";
}

TEST(AugmentLoader, RefusesGeometricAugmentationWithAnOracleHook) {
  const auto ds = solid_dataset(fresh_dir(), 2);
  const OracleFn hook = [](int64_t, const Sample&, bool) { return Tensor::zeros({1, 2, 2}); };
  LoaderOptions o = geometric(0.5, false);
  std::string m = message_of([&] { DataLoader dl(ds, o, hook); });
  EXPECT_NE(m.find("augment.mosaic (0.5)"), std::string::npos) << m;
  EXPECT_NE(m.find("oracle hook"), std::string::npos) << m;
  o = geometric(0.0, true);
  m = message_of([&] { DataLoader dl(ds, o, hook); });
  EXPECT_NE(m.find("augment.random_perspective (on)"), std::string::npos) << m;
  o = geometric(0.0, false);  // HSV + flip with a hook: accepted
  EXPECT_NO_THROW(DataLoader dl(ds, o, hook));
  o = geometric(1.0, true);
  o.augment.enabled = false;  // validation: the geometric options are inert
  EXPECT_NO_THROW(DataLoader dl(ds, o, hook));
  o = geometric(1.5, false);
  m = message_of([&] { DataLoader dl(ds, o); });
  EXPECT_NE(m.find("augment.mosaic must be in [0, 1], got 1.5"), std::string::npos) << m;
  o = geometric(1.0, false);
  o.imgsz = 47;
  m = message_of([&] { DataLoader dl(ds, o); });
  EXPECT_NE(m.find("even imgsz"), std::string::npos) << m;
  o = geometric(0.0, true);
  o.augment.scale = -0.1;
  m = message_of([&] { DataLoader dl(ds, o); });
  EXPECT_NE(m.find("augment.scale must be finite and >= 0, got -0.1"), std::string::npos) << m;
}

}  // namespace
}  // namespace auxft::data
