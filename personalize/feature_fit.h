// How much of one pooled feature is a linear function of another (issue 11
// item 5's diagnostic: is pooled R1 of the distilled model just a linear map
// of its own pooled [P3|P4|P5]? Then, on the same backbone, `auxft` cannot
// beat `concat` by more than what a linear metric change gives).
//
// Ordinary least squares with an intercept, Y ~ X B + 1 b0 (rows = samples),
// solved on the centred data, Xc B = Yc, b0 = mean(Y) - mean(X) B:
//   n_fit > dim(X): complete orthogonal decomposition of Xc (the least-squares
//                   solution of least norm; constant or collinear columns,
//                   common in pooled SiLU features, need no special case);
//   n_fit <= dim(X): Xc has rank < dim(X) and the fit interpolates, so ridge
//                   (Xc'Xc + lambda I) B = Xc'Yc with lambda = 1e-6 trace(Xc'Xc) / dim(X),
//                   flagged in the result.
// R^2 = 1 - SS_res / SS_tot, both summed over every output column, SS_tot
// around the scored rows' own column means.
#pragma once

#include <Eigen/Dense>
#include <cstdint>
#include <vector>

namespace auxft::personalize {

struct LinearFit {
  Eigen::MatrixXd weights;      // dim(X) x dim(Y)
  Eigen::RowVectorXd intercept; // dim(Y)
  bool ridge = false;
  double lambda = 0;
};

// Throws std::invalid_argument on mismatched rows or fewer than 2 rows.
LinearFit fit_linear(const Eigen::MatrixXd& x, const Eigen::MatrixXd& y);
// 1 - SS_res / SS_tot of fit on (x, y); throws when SS_tot is 0 (constant y).
double r_squared(const LinearFit& fit, const Eigen::MatrixXd& x, const Eigen::MatrixXd& y);

struct FeatureR2 {
  double in_sample = 0;     // fit on every row, scored on every row
  double held_out = 0;      // fit on the even-indexed rows, scored on the odd ones
  int64_t rows = 0, in_dim = 0, out_dim = 0;
  bool ridge_in_sample = false, ridge_held_out = false;
};

// y[i] fitted from x[i] (one sample per index, e.g. one GT box). Throws
// std::invalid_argument on fewer than 4 samples or ragged vectors.
FeatureR2 feature_r2(const std::vector<std::vector<float>>& x, const std::vector<std::vector<float>>& y);

}  // namespace auxft::personalize
