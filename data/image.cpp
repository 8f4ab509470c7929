// Image decode, tensor conversion and box drawing (see data/image.h).
#include "data/image.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

#include "util/atomic_file.h"

namespace auxft::data {

cv::Mat read_image(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec))
    throw std::runtime_error("cannot read image '" + path + "': no such file");
  if (std::filesystem::file_size(path, ec) == 0)
    throw std::runtime_error("cannot read image '" + path + "': empty file");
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

cv::Scalar class_color(int cls) {
  // Hues spread by the golden angle, saturated and bright.
  const double hue = std::fmod(cls * 137.508, 360.0) / 2.0;  // OpenCV hue is 0..180
  cv::Mat hsv(1, 1, CV_8UC3, cv::Scalar(hue, 200, 230)), bgr;
  cv::cvtColor(hsv, bgr, cv::COLOR_HSV2BGR);
  const cv::Vec3b v = bgr.at<cv::Vec3b>(0, 0);
  return {double(v[0]), double(v[1]), double(v[2])};
}

void draw_detections(cv::Mat& img, const std::vector<nn::Detection>& dets, const std::vector<std::string>& names) {
  // Line width as ultralytics' Annotator: max(round((H + W) / 2 * 0.003), 2).
  const int lw = std::max(static_cast<int>(std::lround((img.rows + img.cols) / 2.0 * 0.003)), 2);
  const int tf = std::max(lw - 1, 1);
  const double fs = lw / 3.0;
  for (const nn::Detection& d : dets) {
    const cv::Scalar col = class_color(d.cls);
    const cv::Point p1(static_cast<int>(d.x1), static_cast<int>(d.y1)), p2(static_cast<int>(d.x2), static_cast<int>(d.y2));
    cv::rectangle(img, p1, p2, col, lw, cv::LINE_AA);
    const std::string name = d.cls >= 0 && d.cls < static_cast<int>(names.size()) ? names[d.cls]
                                                                                  : "class" + std::to_string(d.cls);
    char label[256];
    std::snprintf(label, sizeof label, "%s %.2f", name.c_str(), double(d.conf));
    int base = 0;
    const cv::Size ts = cv::getTextSize(label, cv::FONT_HERSHEY_SIMPLEX, fs, tf, &base);
    const bool above = p1.y - ts.height - 3 >= 0;  // label inside the box when it would leave the image
    const cv::Point t1 = p1, t2(p1.x + ts.width, above ? p1.y - ts.height - 3 : p1.y + ts.height + 3);
    cv::rectangle(img, t1, t2, col, cv::FILLED, cv::LINE_AA);
    const cv::Point org(p1.x, above ? p1.y - 2 : p1.y + ts.height + 2);
    cv::putText(img, label, org, cv::FONT_HERSHEY_SIMPLEX, fs, cv::Scalar(255, 255, 255), tf, cv::LINE_AA);
  }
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
  util::write_file_atomic(out, std::string_view(reinterpret_cast<const char*>(bytes.data()), bytes.size()));
  return out;
}

}  // namespace auxft::data
