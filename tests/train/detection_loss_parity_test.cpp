// Detection loss vs an independent PyTorch implementation written from the
// spec (tests/train/ref/detection_loss_ref.py): loss components within 1e-5
// relative, gradients wrt the raw head maps within 1e-4.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>

#include "core/npy.h"
#include "tests/support/reference.h"
#include "core/ops/ops.h"
#include "train/detection_loss.h"

namespace auxft::train {
namespace {

const std::string& reference_dir() {
  static const std::string dir = testing::reference_dir("tests/train/ref/detection_loss_ref.py");
  return dir;
}

double max_rel_diff(const Tensor& a, const Tensor& b, double floor) {
  auto x = a.to_vector(), y = b.to_vector();
  double m = 0;
  for (size_t i = 0; i < x.size(); ++i) m = std::max(m, std::abs(x[i] - y[i]) / std::max(std::abs(y[i]), floor));
  return m;
}

class DetectionLossParity : public ::testing::TestWithParam<std::string> {};

TEST_P(DetectionLossParity, matches_reference) {
  const std::string dir = reference_dir() + "/" + GetParam();
  std::vector<Tensor> maps;
  for (int i = 0; i < 3; ++i) maps.push_back(load_npy(dir + "/map" + std::to_string(i) + ".npy").requires_grad_());
  Tensor rows = load_npy(dir + "/targets.npy");
  std::vector<TargetBox> targets;
  for (int64_t r = 0; r < (rows.numel() ? rows.size(0) : 0); ++r)
    targets.push_back({static_cast<int64_t>(rows.at({r, 0})), static_cast<int64_t>(rows.at({r, 1})), rows.at({r, 2}),
                       rows.at({r, 3}), rows.at({r, 4}), rows.at({r, 5})});
  DetectionLossConfig cfg;
  cfg.nc = static_cast<int64_t>(load_npy(dir + "/meta.npy").at({0}));
  const std::vector<double> expect = load_npy(dir + "/expect.npy").to_vector();

  DetectionLossResult res = detection_loss(maps, targets, cfg);
  EXPECT_EQ(res.num_foreground, static_cast<int64_t>(expect[4]));
  auto rel = [](double a, double b) { return std::abs(a - b) / std::max(std::abs(b), 1e-12); };
  if (expect[0] == 0) EXPECT_EQ(res.box, 0.0); else EXPECT_LT(rel(res.box, expect[0]), 1e-5) << res.box << " vs " << expect[0];
  EXPECT_LT(rel(res.cls, expect[1]), 1e-5) << res.cls << " vs " << expect[1];
  if (expect[2] == 0) EXPECT_EQ(res.dfl, 0.0); else EXPECT_LT(rel(res.dfl, expect[2]), 1e-5) << res.dfl << " vs " << expect[2];
  EXPECT_LT(rel(res.total.item(), expect[3]), 1e-5);

  res.total.backward();
  for (int i = 0; i < 3; ++i) {
    Tensor ref = load_npy(dir + "/grad" + std::to_string(i) + ".npy");
    ASSERT_TRUE(maps[i].grad().defined());
    // Relative to the gradient's scale (entries near 0 compare absolutely).
    double scale = 0;
    for (double v : ref.to_vector()) scale = std::max(scale, std::abs(v));
    EXPECT_LT(max_rel_diff(maps[i].grad(), ref, 1e-3 * scale), 1e-4) << "map " << i;
  }
}

INSTANTIATE_TEST_SUITE_P(Cases, DetectionLossParity,
                         ::testing::Values("basic", "many_tiny_border", "empty", "three_images"));

TEST(DetectionLoss, float32_matches_float64) {
  const std::string dir = reference_dir() + "/three_images";
  std::vector<Tensor> m64, m32;
  for (int i = 0; i < 3; ++i) {
    m64.push_back(load_npy(dir + "/map" + std::to_string(i) + ".npy"));
    m32.push_back(m64.back().to(DType::f32));
  }
  Tensor rows = load_npy(dir + "/targets.npy");
  std::vector<TargetBox> targets;
  for (int64_t r = 0; r < rows.size(0); ++r)
    targets.push_back({static_cast<int64_t>(rows.at({r, 0})), static_cast<int64_t>(rows.at({r, 1})), rows.at({r, 2}),
                       rows.at({r, 3}), rows.at({r, 4}), rows.at({r, 5})});
  DetectionLossConfig cfg;
  cfg.nc = 12;
  auto a = detection_loss(m64, targets, cfg), b = detection_loss(m32, targets, cfg);
  EXPECT_NEAR(b.total.item(), a.total.item(), 1e-4 * a.total.item());
  EXPECT_EQ(a.num_foreground, b.num_foreground);
}

TEST(DetectionLoss, bad_targets_are_named) {
  DetectionLossConfig cfg;
  cfg.nc = 3;
  std::vector<Tensor> maps{Tensor::zeros({1, 67, 2, 2}), Tensor::zeros({1, 67, 1, 1}), Tensor::zeros({1, 67, 1, 1})};
  try {
    detection_loss(maps, {{0, 7, 0.5, 0.5, 0.1, 0.1}}, cfg);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("class 7"), std::string::npos);
  }
  EXPECT_THROW(detection_loss(maps, {{3, 0, 0.5, 0.5, 0.1, 0.1}}, cfg), std::invalid_argument);
  EXPECT_THROW(detection_loss({Tensor::zeros({1, 60, 2, 2})}, {}, cfg), std::invalid_argument);
}

}  // namespace
}  // namespace auxft::train
