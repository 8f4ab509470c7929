// Optimizer::load_state on a damaged checkpoint whose slot key has no index
// ("g.x.m"): the error names the entry, instead of the bare "stoul".
#include <gtest/gtest.h>

#include "train/optimizer.h"

namespace auxft::train {
namespace {

TEST(OptimizerState, ASlotKeyWithoutAnIndexNamesTheEntry) {
  Tensor p = Tensor::from_vector({1, 2, 3}, {3}, DType::f64).requires_grad_();
  Adam opt(std::vector<ParamGroup>{{"g", {p}, 1e-2, 1e-3, 1e-2, 1e-3}});
  std::vector<std::pair<std::string, Tensor>> state{{"g.x.m", Tensor::zeros({3}, DType::f64)},
                                                    {"steps", Tensor::scalar(1.0, DType::f64)}};
  try {
    opt.load_state(state);
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(std::string(e.what()), "optimizer state: entry 'g.x.m' [3] matches no parameter");
  }
  state[0].first = "g.0.m";  // the same entry with its index loads
  opt.load_state(state);
}

}  // namespace
}  // namespace auxft::train
