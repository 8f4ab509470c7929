// Image I/O for inference: decode (BGR, EXIF orientation applied), the
// network input tensor (RGB, /255, [1, 3, H, W] float32) and atomic image
// writes. Drawing detections is export/draw_detections.h (it needs nn/).
#pragma once

#include <filesystem>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "core/tensor.h"

namespace auxft::data {

// cv::imread(IMREAD_COLOR). Throws std::runtime_error("cannot read image
// '<path>': ...") if the file is missing, empty or cannot be decoded.
cv::Mat read_image(const std::string& path);

// 8-bit BGR (or gray / BGRA, converted) HxW -> [1, 3, H, W] RGB in [0, 1].
Tensor image_to_tensor(const cv::Mat& bgr, DType dt = DType::f32);

// Encodes `img` by dst's extension (as .jpg when OpenCV has no encoder for
// it) and writes it atomically (util/atomic_file.h). Returns the path written.
// Throws std::runtime_error naming the file.
std::filesystem::path write_image_atomic(const std::filesystem::path& dst, const cv::Mat& img);

}  // namespace auxft::data
