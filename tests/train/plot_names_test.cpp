// Class names are data: a control byte in one is drawn as \xNN in every
// training plot (issue 15), never handed raw to cv::putText (which would draw
// it as '?', hiding that the name holds an escape sequence). Each plot is
// drawn with the hostile names and with the names OpenCV would have drawn
// raw (control bytes as '?'): the pictures must differ; the same names twice
// must give the same picture (so a difference is the text's).
#include <gtest/gtest.h>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <filesystem>
#include <string>
#include <vector>

#include "core/random.h"
#include "tests/support/temp_dirs.h"
#include "train/confusion_matrix.h"
#include "train/plot_batches.h"
#include "train/plot_confusion.h"
#include "train/plot_labels.h"

namespace auxft::train {
namespace {

namespace fs = std::filesystem;
using Names = std::vector<std::string>;

const Names kHostile = {"cup\x1b[31m", "two\nlines", "plain"};
const Names kAsOpenCvDrawsThemRaw = {"cup?[31m", "two?lines", "plain"};

bool same_pixels(const fs::path& a, const fs::path& b) {
  const cv::Mat x = cv::imread(a.string(), cv::IMREAD_UNCHANGED), y = cv::imread(b.string(), cv::IMREAD_UNCHANGED);
  EXPECT_FALSE(x.empty()) << a;
  EXPECT_FALSE(y.empty()) << b;
  return x.size() == y.size() && x.type() == y.type() && cv::norm(x, y, cv::NORM_INF) == 0;
}

// plot(names, path) drawn three times: hostile, hostile again, as OpenCV would draw them raw.
template <typename Plot>
void expect_escaped(const std::string& file, Plot plot) {
  const fs::path d = auxft::testing::process_temp_dir("plot_names");
  const fs::path a = d / ("a_" + file), again = d / ("again_" + file), raw = d / ("raw_" + file);
  plot(kHostile, a);
  plot(kHostile, again);
  plot(kAsOpenCvDrawsThemRaw, raw);
  EXPECT_TRUE(same_pixels(a, again)) << file << " is not deterministic";
  EXPECT_FALSE(same_pixels(a, raw)) << file << ": the control bytes were drawn raw";
}

TEST(PrintableNames, ConfusionMatrixTickLabels) {
  ConfusionMatrix m(3);
  m.add_image({{{0, 0, 10, 10}, 0.9, 0}, {{40, 40, 50, 50}, 0.9, 2}}, {{{0, 0, 10, 10}, 0}, {{20, 20, 30, 30}, 1}});
  expect_escaped("cm.png", [&](const Names& names, const fs::path& p) { plot_confusion_matrix(p, m, names, false); });
}

TEST(PrintableNames, LabelsHistogramBars) {
  std::vector<data::Box> boxes;
  for (int i = 0; i < 30; ++i) boxes.push_back({i % 3, 0.5f, 0.5f, 0.2f, 0.2f});
  expect_escaped("labels.jpg", [&](const Names& names, const fs::path& p) { plot_labels(p.string(), boxes, names); });
}

TEST(PrintableNames, BatchMosaicLabelsAndFileNames) {
  Generator gen(5);
  TrainBatch b;
  b.images = Tensor::rand({2, 3, 64, 64}, gen);
  for (int i = 0; i < 2; ++i) b.targets.push_back({i, i, 0.5, 0.5, 0.6, 0.4});
  b.paths = {"/data/images/ok.jpg", "/data/images/ok2.jpg"};
  expect_escaped("train_batch0.jpg", [&](const Names& names, const fs::path& p) {
    save_train_batch(p.parent_path().string(), 0, b, names);
    fs::rename(p.parent_path() / "train_batch0.jpg", p);
  });
  // A file name with a control byte is escaped too.
  const fs::path d = auxft::testing::process_temp_dir("plot_names");
  b.paths = {"/data/images/o\x1b[2Jk.jpg", "/data/images/ok2.jpg"};
  save_train_batch(d.string(), 1, b, {"a", "b"});
  b.paths = {"/data/images/o?[2Jk.jpg", "/data/images/ok2.jpg"};
  save_train_batch(d.string(), 2, b, {"a", "b"});
  EXPECT_FALSE(same_pixels(d / "train_batch1.jpg", d / "train_batch2.jpg"));
}

}  // namespace
}  // namespace auxft::train
