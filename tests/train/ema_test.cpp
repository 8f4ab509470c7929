// The Ema interface: make_ema kinds, the swap guard (also on an exception),
// checkpoint restore, and BlendEma / ModelEma values on hand-computed steps.
#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>

#include "train/ema.h"

namespace auxft::train {
namespace {

NamedTensors two_tensors(double w, double n) {
  return {{"model.0.conv.weight", Tensor::from_vector({w, w + 1}, {2}, DType::f64)},
          {"model.0.bn.num_batches_tracked", Tensor::from_indices({static_cast<int64_t>(n)}, {1})}};
}

TEST(EmaKinds, MakeEmaBuildsEachKind) {
  NamedTensors live = two_tensors(1.0, 3);
  auto blend = make_ema("blend", live), model = make_ema("model", live), none = make_ema("none", live);
  EXPECT_NE(dynamic_cast<BlendEma*>(blend.get()), nullptr);
  EXPECT_NE(dynamic_cast<ModelEma*>(model.get()), nullptr);
  EXPECT_NE(dynamic_cast<NoEma*>(none.get()), nullptr);
  EXPECT_FALSE(blend->evaluates_shadow());
  EXPECT_TRUE(model->evaluates_shadow());
  EXPECT_FALSE(none->evaluates_shadow());
  EXPECT_FALSE(blend->keeps_update_count());
  EXPECT_TRUE(model->keeps_update_count());
  EXPECT_EQ(blend->shadow().size(), 2u);
  EXPECT_EQ(model->shadow().size(), 2u);
  EXPECT_TRUE(none->shadow().empty());
  // The shadow is a copy: changing the live model leaves it alone.
  live[0].second.fill_(9.0);
  EXPECT_EQ(model->shadow()[0].second.to_vector(), (std::vector<double>{1.0, 2.0}));
  EXPECT_EQ(model->shadow()[1].second.to_vector(), (std::vector<double>{3.0}));
  EXPECT_EQ(model->shadow()[1].second.dtype(), DType::i64);
}

TEST(EmaKinds, UnknownKindIsNamed) {
  try {
    make_ema("swa", two_tensors(1.0, 0));
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(std::string(e.what()), "ema: unknown kind 'swa' (expected blend, model or none)");
  }
}

TEST(EmaKinds, NoEmaLeavesTheModelAlone) {
  NamedTensors live = two_tensors(1.0, 0);
  auto none = make_ema("none", live);
  none->update(live, 10);
  none->restore_shadow(two_tensors(5.0, 1), "state.safetensors");  // ignored
  EXPECT_EQ(live[0].second.to_vector(), (std::vector<double>{1.0, 2.0}));
  EXPECT_EQ(none->updates(), 0);
}

// make_ema("blend"): BN running statistics follow the live model (copied at
// each blend) unless EmaScope::blend_bn_statistics (--ema-blend-bn, the
// reference), which averages them like the weights.
TEST(EmaValues, BlendCopiesBnRunningStatisticsUnlessAskedToBlendThem) {
  for (bool blend_bn : {false, true}) {
    NamedTensors live = {{"model.0.conv.weight", Tensor::from_vector({1.0}, {1}, DType::f64)},
                         {"model.0.bn.running_mean", Tensor::from_vector({0.0}, {1}, DType::f64)},
                         {"model.0.bn.running_var", Tensor::from_vector({1.0}, {1}, DType::f64)}};
    EmaScope scope;
    scope.blend_bn_statistics = blend_bn;
    auto ema = make_ema("blend", live, scope);
    live[0].second.fill_(2.0);
    live[1].second.fill_(5.0);
    live[2].second.fill_(3.0);
    ema->update(live, 10);
    EXPECT_DOUBLE_EQ(live[0].second.to_vector()[0], 0.6 * 1.0 + 0.4 * 2.0) << blend_bn;  // weights always blend
    EXPECT_DOUBLE_EQ(live[1].second.to_vector()[0], blend_bn ? 0.4 * 5.0 : 5.0) << blend_bn;
    EXPECT_DOUBLE_EQ(live[2].second.to_vector()[0], blend_bn ? 0.6 * 1.0 + 0.4 * 3.0 : 3.0) << blend_bn;
    EXPECT_DOUBLE_EQ(ema->shadow()[1].second.to_vector()[0], live[1].second.to_vector()[0]);
  }
}

TEST(EmaValues, BlendEveryTenStepsByHand) {
  NamedTensors live = two_tensors(1.0, 0);
  BlendEma ema(live);  // keep 0.6, every 10
  live[0].second.copy_(Tensor::from_vector({2.0, 4.0}, {2}, DType::f64));
  live[1].second.fill_(7);
  ema.update(live, 10);
  // 0.6 * {1, 2} + 0.4 * {2, 4}, in the live model too; the counter is copied.
  EXPECT_EQ(live[0].second.to_vector(), (std::vector<double>{0.6 * 1.0 + 0.4 * 2.0, 0.6 * 2.0 + 0.4 * 4.0}));
  EXPECT_EQ(ema.shadow()[0].second.to_vector(), live[0].second.to_vector());
  EXPECT_EQ(ema.shadow()[1].second.to_vector(), (std::vector<double>{7.0}));
  // A second blend starts from the first.
  live[0].second.fill_(0.0);
  ema.update(live, 20);
  EXPECT_EQ(live[0].second.at({0}), 0.6 * (0.6 * 1.0 + 0.4 * 2.0) + 0.4 * 0.0);
}

TEST(EmaValues, ModelEmaTwoUpdatesByHand) {
  NamedTensors live = two_tensors(0.0, 0);
  ModelEma ema(live);
  live[0].second.fill_(1.0);
  ema.update(live, 1);
  const double d1 = 0.9999 * (1 - std::exp(-1.0 / 2000.0)), d2 = 0.9999 * (1 - std::exp(-2.0 / 2000.0));
  const double s1 = d1 * 0.0 + (1 - d1) * 1.0;
  EXPECT_EQ(ema.shadow()[0].second.at({0}), s1);
  live[0].second.fill_(3.0);
  ema.update(live, 2);
  EXPECT_EQ(ema.shadow()[0].second.at({0}), d2 * s1 + (1 - d2) * 3.0);
  EXPECT_EQ(ema.updates(), 2);
  EXPECT_EQ(live[0].second.at({0}), 3.0);  // live model untouched
}

TEST(EmaValues, AMismatchedLiveListIsRefused) {
  NamedTensors live = two_tensors(0.0, 0);
  ModelEma ema(live);
  NamedTensors other{{"model.1.conv.weight", live[0].second}, live[1]};
  EXPECT_THROW(ema.update(other, 1), std::invalid_argument);
}

TEST(EmaGuard, SwapsTheShadowInAndBack) {
  NamedTensors live = two_tensors(0.0, 0);
  ModelEma ema(live);
  live[0].second.fill_(1.0);
  ema.update(live, 1);
  const std::vector<double> shadow = ema.shadow()[0].second.to_vector();
  {
    EmaSwapGuard guard(ema, live);
    EXPECT_EQ(live[0].second.to_vector(), shadow);
  }
  EXPECT_EQ(live[0].second.to_vector(), (std::vector<double>{1.0, 1.0}));
}

TEST(EmaGuard, RestoresTheLiveWeightsWhenAnExceptionIsThrown) {
  NamedTensors live = two_tensors(0.0, 0);
  ModelEma ema(live);
  live[0].second.fill_(1.0);
  ema.update(live, 1);
  try {
    EmaSwapGuard guard(ema, live);
    EXPECT_NE(live[0].second.at({0}), 1.0);
    throw std::runtime_error("validation failed");
  } catch (const std::runtime_error&) {
  }
  EXPECT_EQ(live[0].second.to_vector(), (std::vector<double>{1.0, 1.0}));
}

TEST(EmaGuard, LeavesTheLiveModelForKindsThatDoNotEvaluateTheShadow) {
  NamedTensors live = two_tensors(0.0, 0);
  BlendEma ema(live);
  live[0].second.fill_(1.0);
  EmaSwapGuard guard(ema, live);
  EXPECT_EQ(live[0].second.to_vector(), (std::vector<double>{1.0, 1.0}));
}

TEST(EmaRestore, CopiesASavedShadowAndNamesTheFileOnAMismatch) {
  NamedTensors live = two_tensors(0.0, 0);
  ModelEma ema(live);
  ema.restore_shadow(two_tensors(4.0, 5), "w/last_state.safetensors");
  EXPECT_EQ(ema.shadow()[0].second.to_vector(), (std::vector<double>{4.0, 5.0}));
  EXPECT_EQ(ema.shadow()[1].second.to_vector(), (std::vector<double>{5.0}));
  NamedTensors renamed = two_tensors(4.0, 5);
  renamed[0].first = "model.9.conv.weight";
  try {
    ema.restore_shadow(renamed, "w/last_state.safetensors");
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_EQ(std::string(e.what()),
              "w/last_state.safetensors: EMA entry 'model.9.conv.weight' where 'model.0.conv.weight' was expected");
  }
  try {
    ema.restore_shadow({renamed[1]}, "w/last_state.safetensors");
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_EQ(std::string(e.what()), "w/last_state.safetensors: EMA entries do not match the model");
  }
}

}  // namespace
}  // namespace auxft::train
