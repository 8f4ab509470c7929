// Batch mosaics as ultralytics' plot_images: train_batchK.jpg (the augmented
// training batch with its boxes), val_batchK_labels.jpg and val_batchK_pred.jpg
// (a validation batch with its labels, and with its detections of conf > 0.25).
// Up to 16 images in a near-square grid, each tile at most 1920 / grid pixels
// and small inputs scaled up to 320 px so that the labels stay readable, the
// file name in the tile's corner. Box labels ("name" or "name 0.87") never
// overprint each other or the file name and never leave their tile: each is
// placed above the box, else inside it, else below it, else stacked down
// beside it, and left out when no place is free (the box is still drawn).
#pragma once

#include <opencv2/core.hpp>

#include <string>
#include <vector>

#include "core/tensor.h"
#include "train/batch_source.h"

namespace auxft::train {

struct DrawnBox {
  double x1 = 0, y1 = 0, x2 = 0, y2 = 0;  // input pixels of the image's row
  int64_t cls = 0;
  double conf = -1;                       // < 0: a label (no score shown)
};

// ultralytics' 20-colour palette (BGR), by class.
cv::Scalar palette_color(int64_t cls);

// images [B, 3, H, W] float RGB in [0, 1]; boxes[i] and paths[i] for row i (paths may be empty).
cv::Mat batch_mosaic(const Tensor& images, const std::vector<std::vector<DrawnBox>>& boxes,
                     const std::vector<std::string>& paths, const std::vector<std::string>& names);

// train_batch<k>.jpg in dir: the batch as the model sees it, its boxes drawn.
void save_train_batch(const std::string& dir, int64_t k, const TrainBatch& b, const std::vector<std::string>& names);

// Places text boxes so that none overlaps another or leaves `bounds`.
class LabelPlacer {
 public:
  explicit LabelPlacer(cv::Rect bounds) : bounds_(bounds) {}
  // The first free spot for a size x label among the candidates for box
  // (above, inside, below, then stacked downwards), clamped into bounds;
  // false when none is free. A placed spot is taken.
  bool place(const cv::Rect& box, cv::Size size, cv::Rect& spot);
  void reserve(const cv::Rect& r) { taken_.push_back(r); }

 private:
  bool free(const cv::Rect& r) const;
  cv::Rect bounds_;
  std::vector<cv::Rect> taken_;
};

}  // namespace auxft::train
