// Linear fit and R^2 between pooled features (see feature_fit.h).
#include "personalize/feature_fit.h"

#include <stdexcept>
#include <string>

namespace auxft::personalize {
namespace {

Eigen::MatrixXd to_matrix(const std::vector<std::vector<float>>& rows, const char* what) {
  const size_t n = rows.size(), d = rows.empty() ? 0 : rows[0].size();
  Eigen::MatrixXd m(static_cast<Eigen::Index>(n), static_cast<Eigen::Index>(d));
  for (size_t i = 0; i < n; ++i) {
    if (rows[i].size() != d)
      throw std::invalid_argument(std::string("feature_r2: ") + what + " vector " + std::to_string(i) + " has " +
                                  std::to_string(rows[i].size()) + " values, the first has " + std::to_string(d));
    for (size_t j = 0; j < d; ++j) m(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j)) = rows[i][j];
  }
  return m;
}

// Rows first, first + 2, first + 4, ...
Eigen::MatrixXd every_other_row(const Eigen::MatrixXd& m, Eigen::Index first) {
  Eigen::MatrixXd out((m.rows() - first + 1) / 2, m.cols());
  for (Eigen::Index i = first, k = 0; i < m.rows(); i += 2, ++k) out.row(k) = m.row(i);
  return out;
}

}  // namespace

LinearFit fit_linear(const Eigen::MatrixXd& x, const Eigen::MatrixXd& y) {
  if (x.rows() != y.rows())
    throw std::invalid_argument("fit_linear: " + std::to_string(x.rows()) + " input rows vs " +
                                std::to_string(y.rows()) + " target rows");
  if (x.rows() < 2) throw std::invalid_argument("fit_linear: needs at least 2 rows, got " + std::to_string(x.rows()));
  const Eigen::RowVectorXd mx = x.colwise().mean(), my = y.colwise().mean();
  const Eigen::MatrixXd xc = x.rowwise() - mx, yc = y.rowwise() - my;
  LinearFit f;
  if (x.rows() > x.cols()) {
    f.weights = xc.completeOrthogonalDecomposition().solve(yc);
  } else {
    const Eigen::MatrixXd gram = xc.transpose() * xc;
    f.ridge = true;
    f.lambda = 1e-6 * gram.trace() / static_cast<double>(x.cols());
    if (f.lambda > 0) {
      const Eigen::MatrixXd a = gram + f.lambda * Eigen::MatrixXd::Identity(x.cols(), x.cols());
      f.weights = a.ldlt().solve(xc.transpose() * yc);
    } else {
      f.weights = Eigen::MatrixXd::Zero(x.cols(), y.cols());  // constant inputs carry nothing
    }
  }
  f.intercept = my - mx * f.weights;
  return f;
}

double r_squared(const LinearFit& fit, const Eigen::MatrixXd& x, const Eigen::MatrixXd& y) {
  const Eigen::MatrixXd pred = (x * fit.weights).rowwise() + fit.intercept;
  const double ss_res = (y - pred).squaredNorm();
  const double ss_tot = (y.rowwise() - y.colwise().mean()).squaredNorm();
  if (ss_tot <= 0) throw std::invalid_argument("r_squared: the targets are constant (SS_tot = 0)");
  return 1.0 - ss_res / ss_tot;
}

FeatureR2 feature_r2(const std::vector<std::vector<float>>& x, const std::vector<std::vector<float>>& y) {
  if (x.size() != y.size())
    throw std::invalid_argument("feature_r2: " + std::to_string(x.size()) + " inputs vs " + std::to_string(y.size()) +
                                " targets");
  if (x.size() < 4) throw std::invalid_argument("feature_r2: needs at least 4 samples, got " + std::to_string(x.size()));
  const Eigen::MatrixXd mx = to_matrix(x, "input"), my = to_matrix(y, "target");
  FeatureR2 r;
  r.rows = mx.rows();
  r.in_dim = mx.cols();
  r.out_dim = my.cols();
  const LinearFit all = fit_linear(mx, my);
  r.in_sample = r_squared(all, mx, my);
  r.ridge_in_sample = all.ridge;
  const LinearFit even = fit_linear(every_other_row(mx, 0), every_other_row(my, 0));
  r.held_out = r_squared(even, every_other_row(mx, 1), every_other_row(my, 1));
  r.ridge_held_out = even.ridge;
  return r;
}

}  // namespace auxft::personalize
