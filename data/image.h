// Image I/O for inference: decode (BGR, EXIF orientation applied), the
// network input tensor (RGB, /255, [1, 3, H, W] float32) and annotation
// (boxes with class names and scores).
#pragma once

#include <filesystem>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "core/tensor.h"
#include "nn/yolo/postprocess.h"

namespace auxft::data {

// cv::imread(IMREAD_COLOR). Throws std::runtime_error("cannot read image
// '<path>': ...") if the file is missing, empty or cannot be decoded.
cv::Mat read_image(const std::string& path);

// 8-bit BGR (or gray / BGRA, converted) HxW -> [1, 3, H, W] RGB in [0, 1].
Tensor image_to_tensor(const cv::Mat& bgr, DType dt = DType::f32);

// Draws each detection (box in the image's pixel frame) with "name 0.87".
// names[cls] if present, else "class<cls>".
void draw_detections(cv::Mat& bgr, const std::vector<nn::Detection>& dets, const std::vector<std::string>& names);

// Encodes `img` by dst's extension (as .jpg when OpenCV has no encoder for
// it) and writes it atomically (util/atomic_file.h). Returns the path written.
// Throws std::runtime_error naming the file.
std::filesystem::path write_image_atomic(const std::filesystem::path& dst, const cv::Mat& img);

// A stable colour per class (BGR).
cv::Scalar class_color(int cls);

}  // namespace auxft::data
