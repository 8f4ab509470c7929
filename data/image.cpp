// Image decode, tensor conversion and atomic image writes (see data/image.h).
#include "data/image.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

#include "data/image_header.h"
#include "util/atomic_file.h"

namespace auxft::data {

cv::Mat read_image(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec))
    throw std::runtime_error("cannot read image '" + path + "': no such file");
  if (std::filesystem::file_size(path, ec) == 0)
    throw std::runtime_error("cannot read image '" + path + "': empty file");
  check_image_pixels(path);  // the header's size, before the decoder allocates (data/image_header.h)
  cv::Mat img;
  try {
    img = cv::imread(path, cv::IMREAD_COLOR);
  } catch (const cv::Exception& e) {
    throw std::runtime_error("cannot read image '" + path + "': " + e.what());
  }
  if (img.empty()) throw std::runtime_error("cannot read image '" + path + "': corrupt or unsupported format");
  return img;
}

Tensor image_to_tensor(const cv::Mat& img, DType dt) {
  if (img.empty() || img.depth() != CV_8U)
    throw std::invalid_argument("image_to_tensor: expected a non-empty 8-bit image");
  cv::Mat bgr;
  if (img.channels() == 1)
    cv::cvtColor(img, bgr, cv::COLOR_GRAY2BGR);
  else if (img.channels() == 4)
    cv::cvtColor(img, bgr, cv::COLOR_BGRA2BGR);
  else
    bgr = img;
  const int64_t H = bgr.rows, W = bgr.cols;
  Tensor t = Tensor::empty({1, 3, H, W}, dt);
  dispatch_float("image_to_tensor", dt, [&](auto tag) {
    using T = decltype(tag);
    T* d = t.data<T>();
    const T inv = T(1) / T(255);
    for (int64_t y = 0; y < H; ++y) {
      const uint8_t* row = bgr.ptr<uint8_t>(static_cast<int>(y));
      for (int64_t x = 0; x < W; ++x)
        for (int64_t c = 0; c < 3; ++c)  // BGR -> RGB: output channel c reads input channel 2 - c
          d[(c * H + y) * W + x] = static_cast<T>(row[x * 3 + (2 - c)]) * inv;
    }
  });
  return t;
}

std::filesystem::path write_image_atomic(const std::filesystem::path& dst, const cv::Mat& img) {
  std::vector<uchar> bytes;
  std::filesystem::path out = dst;
  bool ok = false;
  try {
    ok = cv::imencode(dst.extension().string(), img, bytes);
  } catch (const cv::Exception&) {  // no encoder for this extension
  }
  if (!ok) {
    out.replace_extension(".jpg");
    if (!cv::imencode(".jpg", img, bytes)) throw std::runtime_error("cannot encode " + out.string());
  }
  const std::string_view view(reinterpret_cast<const char*>(bytes.data()), bytes.size());
  util::write_file_atomic_parts(out, std::span<const std::string_view>(&view, 1), util::Sync::rename_only);  // regenerable
  return out;
}

}  // namespace auxft::data
