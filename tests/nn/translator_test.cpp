// The Translator: parity with a PyTorch reference for all four variants and
// both resampling rules, the reference's parameter names and counts, the
// rule table, and a fast-mode gradient check through the whole block.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>

#include "core/npy.h"
#include "tests/support/reference.h"
#include "nn/translator.h"
#include "tests/gradcheck/gradcheck.h"

namespace auxft::nn {
namespace {

const std::string& ref_dir() {
  static const std::string dir = testing::reference_dir("tests/nn/ref/translator_ref.py");
  return dir;
}

TranslatorConfig small_config(TranslatorVariant v, ResampleRule r) {
  TranslatorConfig c;
  c.variant = v;
  c.resample = r;
  c.in_channels = {8, 12, 16};
  c.oracle_dim = 20;
  return c;
}

class TranslatorParity : public ::testing::TestWithParam<std::tuple<std::string, std::string>> {};

TEST_P(TranslatorParity, matches_pytorch) {
  const auto& [variant, rule] = GetParam();
  Translator t(small_config(parse_translator_variant(variant), parse_resample_rule(rule)));
  t.to(DType::f64);
  const std::string d = ref_dir() + "/" + variant + "_" + rule;
  NamedTensors weights;
  for (const auto& [name, p] : t.named_parameters()) weights.emplace_back(name, load_npy(d + "/" + name + ".npy"));
  t.load_state_dict(weights);
  std::vector<Tensor> feats;
  for (int i = 0; i < 3; ++i) feats.push_back(load_npy(ref_dir() + "/p" + std::to_string(i) + ".npy"));
  auto R = t.forward(feats, {7, 7});
  for (int i = 0; i < 3; ++i) {
    auto got = R[i].to_vector(), want = load_npy(d + "/r" + std::to_string(i + 1) + ".npy").to_vector();
    ASSERT_EQ(got.size(), want.size());
    double m = 0;
    for (size_t k = 0; k < got.size(); ++k) m = std::max(m, std::abs(got[k] - want[k]) / (std::abs(want[k]) + 1e-6));
    EXPECT_LT(m, 1e-9) << variant << " " << rule << " R" << i + 1;
  }
}

INSTANTIATE_TEST_SUITE_P(Variants, TranslatorParity,
                         ::testing::Combine(::testing::Values("1x1", "3x3", "5x5", "3x3-nonlinear"),
                                            ::testing::Values("reference", "paper")),
                         [](const auto& info) {
                           std::string n = std::get<0>(info.param) + "_" + std::get<1>(info.param);
                           for (char& c : n) if (c == '-') c = '_';
                           return n;
                         });

TEST(Translator, reference_names_and_parameter_counts) {
  // The spec's table (auxft.md §1.2): 64/128/256 -> 384.
  Translator lin(TranslatorConfig{});
  auto names = lin.named_parameters();
  ASSERT_EQ(names.size(), 3u);
  EXPECT_EQ(names[0].first, "fmap1.weight");
  EXPECT_EQ(names[0].second.shape(), (Shape{384, 64, 3, 3}));
  EXPECT_EQ(names[2].first, "fmap3.weight");
  EXPECT_EQ(lin.num_parameters(), 1548288);
  TranslatorConfig c;
  c.variant = TranslatorVariant::k3x3_nonlinear;
  Translator fcn(c);
  EXPECT_EQ(fcn.num_parameters(), 9289728);
  EXPECT_EQ(fcn.named_parameters()[0].first, "fmap11.weight");
  EXPECT_EQ(fcn.named_parameters()[5].first, "fmap23.weight");
  c.variant = TranslatorVariant::k1x1;
  EXPECT_EQ(Translator(c).num_parameters(), 172032);
  c.variant = TranslatorVariant::k5x5;
  EXPECT_EQ(Translator(c).num_parameters(), 4300800);
}

TEST(Translator, resampling_rules_differ_for_p4) {
  // At 672: P3 84 -> 48, P4 42 -> 48, P5 21 -> 48.
  EXPECT_EQ(resampling_for(ResampleRule::reference, 0, 84, 48).mode, InterpMode::area);
  EXPECT_EQ(resampling_for(ResampleRule::reference, 1, 42, 48).mode, InterpMode::bilinear);
  EXPECT_TRUE(resampling_for(ResampleRule::reference, 1, 42, 48).align_corners);
  EXPECT_EQ(resampling_for(ResampleRule::reference, 2, 21, 48).mode, InterpMode::bicubic);
  EXPECT_EQ(resampling_for(ResampleRule::paper, 0, 84, 48).mode, InterpMode::area);
  EXPECT_EQ(resampling_for(ResampleRule::paper, 1, 42, 48).mode, InterpMode::bicubic);  // rho = 1.143 >= 1.1
  EXPECT_EQ(resampling_for(ResampleRule::paper, 1, 46, 48).mode, InterpMode::bilinear); // rho = 1.04
}

TEST(Translator, gradcheck_through_the_block) {
  TranslatorConfig c = small_config(TranslatorVariant::k3x3_nonlinear, ResampleRule::reference);
  c.in_channels = {2, 3, 4};
  c.oracle_dim = 3;
  Generator gen(5);
  auto t = std::make_shared<Translator>(c, &gen);
  t->to(DType::f64);
  std::vector<Tensor> leaves;
  for (const auto& [n, p] : t->named_parameters(true)) leaves.push_back(p.detach().clone());
  const int64_t np = static_cast<int64_t>(leaves.size());
  leaves.push_back(testing::rand_leaf({1, 2, 6, 6}, 1));
  leaves.push_back(testing::rand_leaf({1, 3, 3, 3}, 2));
  leaves.push_back(testing::rand_leaf({1, 4, 2, 2}, 3));
  testing::GradcheckOptions opt;
  opt.max_full_elements = 1;  // fast mode
  auto f = [&](const std::vector<Tensor>& x) {
    t->bind_parameters(std::vector<Tensor>(x.begin(), x.begin() + np));
    auto R = t->forward({x[np], x[np + 1], x[np + 2]}, {5, 5});
    return std::vector<Tensor>{R[0], R[1], R[2]};
  };
  EXPECT_GRADCHECK(testing::gradcheck("translator", f, leaves, 1, opt));
}

TEST(Translator, bad_inputs_are_named) {
  Translator t(small_config(TranslatorVariant::k3x3, ResampleRule::reference));
  EXPECT_THROW(t.forward({Tensor::zeros({1, 8, 4, 4})}, {3, 3}), std::invalid_argument);
  EXPECT_THROW(t.forward({Tensor::zeros({1, 8, 4, 4}), Tensor::zeros({1, 5, 2, 2}), Tensor::zeros({1, 16, 1, 1})}, {3, 3}),
               std::invalid_argument);
  EXPECT_THROW(parse_translator_variant("7x7"), std::invalid_argument);
}

}  // namespace
}  // namespace auxft::nn
