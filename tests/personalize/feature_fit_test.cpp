// The R^2 diagnostic's linear fit (personalize/feature_fit.h) on data with
// known answers: a hand-computed 1-D regression, exactly linear targets
// (R^2 = 1, with constant and duplicated input columns too), independent
// noise (held-out R^2 near 0), the ridge branch when there are no more
// samples than input dims, and the errors.
#include "personalize/feature_fit.h"

#include <gtest/gtest.h>

#include <random>

namespace auxft::personalize {
namespace {

// n rows of d standard normal values.
std::vector<std::vector<float>> gaussian(int n, int d, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> g;
  std::vector<std::vector<float>> out(static_cast<size_t>(n), std::vector<float>(static_cast<size_t>(d)));
  for (auto& row : out)
    for (float& v : row) v = g(rng);
  return out;
}

// y = x A + c with a fixed A (d x k) and c.
std::vector<std::vector<float>> linear_of(const std::vector<std::vector<float>>& x, int k) {
  std::vector<std::vector<float>> y;
  for (const auto& row : x) {
    std::vector<float> out(static_cast<size_t>(k));
    for (int j = 0; j < k; ++j) {
      double s = 0.5 * j - 1.0;  // intercept
      for (size_t i = 0; i < row.size(); ++i) s += row[i] * (0.25 * static_cast<double>((i * 7 + j * 3) % 5) - 0.5);
      out[static_cast<size_t>(j)] = static_cast<float>(s);
    }
    y.push_back(out);
  }
  return y;
}

TEST(FeatureFit, HandComputedOneDimensionalRegression) {
  // x = 0..3, y = 1, 3, 2, 4: slope Sxy/Sxx = 4/5, intercept 2.5 - 0.8 * 1.5 = 1.3,
  // residuals -0.3, 0.9, -0.9, 0.3: SS_res 1.8, SS_tot 5, R^2 = 0.64.
  Eigen::MatrixXd x(4, 1), y(4, 1);
  x << 0, 1, 2, 3;
  y << 1, 3, 2, 4;
  const LinearFit f = fit_linear(x, y);
  EXPECT_FALSE(f.ridge);
  EXPECT_NEAR(f.weights(0, 0), 0.8, 1e-12);
  EXPECT_NEAR(f.intercept(0), 1.3, 1e-12);
  EXPECT_NEAR(r_squared(f, x, y), 0.64, 1e-12);
  // Scored on other rows, SS_tot is around those rows' own mean: x = 4, 5 -> pred 4.5, 5.3;
  // y = 5, 5: SS_tot 0 is an error; y = 4, 6: SS_res 0.25 + 0.49, SS_tot 2 -> 1 - 0.37.
  Eigen::MatrixXd x2(2, 1), y2(2, 1);
  x2 << 4, 5;
  y2 << 4, 6;
  EXPECT_NEAR(r_squared(f, x2, y2), 1.0 - 0.74 / 2.0, 1e-12);
  y2 << 5, 5;
  EXPECT_THROW(r_squared(f, x2, y2), std::invalid_argument);
}

TEST(FeatureFit, ExactlyLinearTargetsGiveOne) {
  auto x = gaussian(60, 6, 1);
  for (auto& row : x) {
    row.push_back(3.0f);    // a constant column
    row.push_back(row[0]);  // a duplicated column: rank deficient, still an exact fit
  }
  const FeatureR2 r = feature_r2(x, linear_of(x, 4));
  EXPECT_EQ(r.rows, 60);
  EXPECT_EQ(r.in_dim, 8);
  EXPECT_EQ(r.out_dim, 4);
  EXPECT_FALSE(r.ridge_in_sample);
  EXPECT_FALSE(r.ridge_held_out);
  EXPECT_NEAR(r.in_sample, 1.0, 1e-9);
  EXPECT_NEAR(r.held_out, 1.0, 1e-9);
}

TEST(FeatureFit, IndependentNoiseHasNoHeldOutFit) {
  const auto x = gaussian(2000, 5, 2), y = gaussian(2000, 3, 3);
  const FeatureR2 r = feature_r2(x, y);
  // In-sample R^2 of noise is about dims / n (0.0025) and never negative; held out about -0.005.
  EXPECT_GE(r.in_sample, 0.0);
  EXPECT_LT(r.in_sample, 0.02);
  EXPECT_LT(std::abs(r.held_out), 0.02);
  EXPECT_LT(r.held_out, r.in_sample);
}

TEST(FeatureFit, PartlyLinearTargetsGiveTheVarianceShare) {
  // y = x0 + e with var(x0) = var(e) = 1: R^2 about 1/2, in and out of sample.
  const auto x = gaussian(4000, 2, 4), e = gaussian(4000, 1, 5);
  std::vector<std::vector<float>> y;
  for (size_t i = 0; i < x.size(); ++i) y.push_back({x[i][0] + e[i][0]});
  const FeatureR2 r = feature_r2(x, y);
  EXPECT_NEAR(r.in_sample, 0.5, 0.03);
  EXPECT_NEAR(r.held_out, 0.5, 0.03);
}

TEST(FeatureFit, RidgeWhenSamplesDoNotExceedDims) {
  // 12 samples, 20 dims: the full fit interpolates (ridge 1e-6 trace/dim keeps it
  // defined), the 6-sample half cannot recover a 20-d map.
  const auto x = gaussian(12, 20, 6);
  const FeatureR2 r = feature_r2(x, gaussian(12, 3, 7));
  EXPECT_TRUE(r.ridge_in_sample);
  EXPECT_TRUE(r.ridge_held_out);
  EXPECT_NEAR(r.in_sample, 1.0, 1e-4);
  EXPECT_LT(r.held_out, 0.5);
  // lambda = 1e-6 trace(Xc'Xc) / dim.
  Eigen::MatrixXd m(3, 4), t(3, 1);
  m << 1, 0, 2, 0, 3, 0, 2, 0, 5, 0, 2, 0;  // centred: columns (-2, 0, 2), 0, 0, 0 -> trace 8
  t << 1, 2, 3;
  const LinearFit f = fit_linear(m, t);
  EXPECT_TRUE(f.ridge);
  EXPECT_NEAR(f.lambda, 1e-6 * 8.0 / 4.0, 1e-18);
  EXPECT_NEAR(r_squared(f, m, t), 1.0, 1e-5);
}

TEST(FeatureFit, Errors) {
  EXPECT_THROW(feature_r2(gaussian(3, 2, 1), gaussian(3, 2, 2)), std::invalid_argument);  // < 4 samples
  EXPECT_THROW(feature_r2(gaussian(5, 2, 1), gaussian(6, 2, 2)), std::invalid_argument);
  auto ragged = gaussian(5, 2, 1);
  ragged[3].push_back(1.0f);
  try {
    feature_r2(ragged, gaussian(5, 2, 2));
    ADD_FAILURE() << "accepted a ragged input";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("input vector 3 has 3 values, the first has 2"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace auxft::personalize
