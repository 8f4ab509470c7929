#include "train/plot_batches.h"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>

#include "train/plot_canvas.h"
#include "util/printable.h"

namespace auxft::train {
namespace {

constexpr int kMaxImages = 16, kMaxSize = 1920, kMinTile = 320;

// The tile of row i as 8-bit BGR, size x size (the input resized).
cv::Mat tile_image(const Tensor& images, int64_t i, int width, int height) {
  const int64_t h = images.size(2), w = images.size(3);
  const float* src = images.data<float>() + i * 3 * h * w;
  cv::Mat bgr(static_cast<int>(h), static_cast<int>(w), CV_8UC3);
  for (int64_t y = 0; y < h; ++y)
    for (int64_t x = 0; x < w; ++x)
      for (int c = 0; c < 3; ++c) {
        const float v = src[(2 - c) * h * w + y * w + x];  // RGB planes -> BGR pixel
        bgr.at<cv::Vec3b>(static_cast<int>(y), static_cast<int>(x))[c] = cv::saturate_cast<uchar>(std::lround(v * 255.0f));
      }
  if (width == w && height == h) return bgr;
  cv::Mat out;
  cv::resize(bgr, out, {width, height}, 0, 0, width > w ? cv::INTER_NEAREST : cv::INTER_AREA);
  return out;
}

std::string label_text(const DrawnBox& b, const std::vector<std::string>& names) {
  std::string name =
      b.cls >= 0 && b.cls < static_cast<int64_t>(names.size()) ? util::printable(names[b.cls]) : std::to_string(b.cls);
  if (b.conf < 0) return name;
  char buf[32];
  std::snprintf(buf, sizeof buf, " %.2f", b.conf);
  return name + buf;
}

// Text ink that reads on the label's background.
cv::Scalar ink_on(const cv::Scalar& bg) {
  const double luma = 0.114 * bg[0] + 0.587 * bg[1] + 0.299 * bg[2];
  return luma > 150 ? plotting::kBlack : plotting::kWhite;
}

}  // namespace

cv::Scalar palette_color(int64_t cls) {
  static const unsigned hex[] = {0xFF3838, 0xFF9D97, 0xFF701F, 0xFFB21D, 0xCFD231, 0x48F90A, 0x92CC17,
                                 0x3DDB86, 0x1A9334, 0x00D4BB, 0x2C99A8, 0x00C2FF, 0x344593, 0x6473FF,
                                 0x0018EC, 0x8438FF, 0x520085, 0xCB38FF, 0xFF95C8, 0xFF37C7};
  const unsigned v = hex[((cls % 20) + 20) % 20];
  return {double(v & 0xFF), double((v >> 8) & 0xFF), double((v >> 16) & 0xFF)};
}

bool LabelPlacer::free(const cv::Rect& r) const {
  for (const cv::Rect& t : taken_)
    if ((t & r).area() > 0) return false;
  return true;
}

bool LabelPlacer::place(const cv::Rect& box, cv::Size size, cv::Rect& spot) {
  if (size.width > bounds_.width || size.height > bounds_.height) return false;
  auto clamped = [&](int x, int y) {
    x = std::clamp(x, bounds_.x, bounds_.x + bounds_.width - size.width);
    y = std::clamp(y, bounds_.y, bounds_.y + bounds_.height - size.height);
    return cv::Rect({x, y}, size);
  };
  std::vector<cv::Rect> candidates{clamped(box.x, box.y - size.height), clamped(box.x, box.y),
                                   clamped(box.x, box.y + box.height)};
  for (int y = box.y + size.height; y < box.y + box.height; y += size.height) candidates.push_back(clamped(box.x, y));
  for (const cv::Rect& c : candidates)
    if (free(c)) {
      spot = c;
      taken_.push_back(c);
      return true;
    }
  return false;
}

cv::Mat batch_mosaic(const Tensor& batch, const std::vector<std::vector<DrawnBox>>& boxes,
                     const std::vector<std::string>& paths, const std::vector<std::string>& names) {
  const Tensor images = batch.dtype() == DType::f32 && batch.is_contiguous() ? batch : batch.to(DType::f32).contiguous_copy();
  const int64_t n = std::min<int64_t>(images.size(0), kMaxImages);
  const int grid = std::max(1, static_cast<int>(std::ceil(std::sqrt(static_cast<double>(n)))));
  const int64_t h = images.size(2), w = images.size(3);
  const double scale = std::min(static_cast<double>(kMaxSize) / grid / std::max(h, w),
                                std::max(1.0, static_cast<double>(kMinTile) / std::max(h, w)));
  const int tw = static_cast<int>(std::lround(w * scale)), th = static_cast<int>(std::lround(h * scale));
  const int rows = static_cast<int>((n + grid - 1) / grid);
  cv::Mat mosaic(rows * th, grid * tw, CV_8UC3, plotting::kWhite);
  const int lw = std::max(2, static_cast<int>(std::lround((tw + th) / 2.0 * 0.004)));
  const double font = std::clamp(th / 640.0, 0.35, 0.6);
  for (int64_t i = 0; i < n; ++i) {
    const cv::Rect tile(static_cast<int>(i % grid) * tw, static_cast<int>(i / grid) * th, tw, th);
    tile_image(images, i, tw, th).copyTo(mosaic(tile));
    LabelPlacer placer(tile);
    int base = 0;
    if (i < static_cast<int64_t>(paths.size()) && !paths[i].empty()) {  // the file name, as ultralytics: 40 characters
      const std::string name = util::printable(std::filesystem::path(paths[i]).filename().string().substr(0, 40));
      const cv::Size ts = cv::getTextSize(name, plotting::kFont, font, 1, &base);
      const cv::Rect r(tile.x + 2, tile.y + 2, std::min(ts.width + 6, tile.width - 4), ts.height + base + 6);
      placer.reserve(r);
      cv::putText(mosaic, name, {r.x + 3, r.y + ts.height + 3}, plotting::kFont, font, {230, 230, 230}, 1, cv::LINE_AA);
    }
    std::vector<DrawnBox> list = i < static_cast<int64_t>(boxes.size()) ? boxes[i] : std::vector<DrawnBox>{};
    std::stable_sort(list.begin(), list.end(), [](const DrawnBox& a, const DrawnBox& b) { return a.conf > b.conf; });
    std::vector<std::pair<cv::Rect, const DrawnBox*>> drawn;
    for (const DrawnBox& b : list) {
      const cv::Rect r(cv::Point(tile.x + static_cast<int>(std::lround(b.x1 * scale)), tile.y + static_cast<int>(std::lround(b.y1 * scale))),
                       cv::Point(tile.x + static_cast<int>(std::lround(b.x2 * scale)), tile.y + static_cast<int>(std::lround(b.y2 * scale))));
      const cv::Rect inside = r & tile;
      if (inside.area() == 0) continue;
      cv::rectangle(mosaic, inside, palette_color(b.cls), lw, cv::LINE_AA);
      drawn.emplace_back(inside, &b);
    }
    for (const auto& [r, b] : drawn) {  // labels after all boxes, so no box line crosses a label
      const std::string text = label_text(*b, names);
      const cv::Size ts = cv::getTextSize(text, plotting::kFont, font, 1, &base);
      cv::Rect spot;
      if (!placer.place(r, {ts.width + 4, ts.height + base + 4}, spot)) continue;
      const cv::Scalar col = palette_color(b->cls);
      cv::rectangle(mosaic, spot, col, cv::FILLED);
      cv::putText(mosaic, text, {spot.x + 2, spot.y + ts.height + 2}, plotting::kFont, font, ink_on(col), 1, cv::LINE_AA);
    }
    cv::rectangle(mosaic, tile, plotting::kWhite, 2);
  }
  return mosaic;
}

void save_train_batch(const std::string& dir, int64_t k, const TrainBatch& b, const std::vector<std::string>& names) {
  const double h = static_cast<double>(b.images.size(2)), w = static_cast<double>(b.images.size(3));
  std::vector<std::vector<DrawnBox>> boxes(static_cast<size_t>(b.images.size(0)));
  for (const TargetBox& t : b.targets)
    if (t.batch_index >= 0 && t.batch_index < static_cast<int64_t>(boxes.size()))
      boxes[t.batch_index].push_back({(t.cx - t.w / 2) * w, (t.cy - t.h / 2) * h, (t.cx + t.w / 2) * w, (t.cy + t.h / 2) * h, t.cls, -1});
  const std::string path = (std::filesystem::path(dir) / ("train_batch" + std::to_string(k) + ".jpg")).string();
  plotting::save_image(path, batch_mosaic(b.images, boxes, b.paths, names));
}

}  // namespace auxft::train
