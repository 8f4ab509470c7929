// train() called as a library with bad options: an out-of-range worker count
// and an empty model scale are errors naming the option, not an abort from
// std::thread or "basic_string::at".
#include <gtest/gtest.h>

#include "tests/train/train_fixture.h"
#include "train/trainer.h"

namespace auxft::train {
namespace {

using testing::invalid_argument_of;

TEST(TrainOptionsMessages, TooManyWorkersIsRejected) {
  TrainOptions o = testing::small_run(testing::trainer_fixture(4), "workers");
  o.distill = false;
  o.workers = 100000;
  EXPECT_EQ(invalid_argument_of(o), "train: workers 100000 is out of range: must be between 0 and 256");
}

TEST(TrainOptionsMessages, EmptyModelScaleIsNamed) {
  TrainOptions o = testing::small_run(testing::trainer_fixture(4), "scale");
  o.distill = false;
  o.model_scale = "";
  EXPECT_EQ(invalid_argument_of(o), "train: model scale '': expected n, s, m, l or x");
}

}  // namespace
}  // namespace auxft::train
