// Pre-decode size checks and decoding of uploads (see upload_image.h).
#include "serve/upload_image.h"

#include <algorithm>
#include <cstdint>

#include <opencv2/imgcodecs.hpp>

#include "data/image_header.h"
#include "serve/json_errors.h"

namespace auxft::serve {
namespace {

data::ImageHeader header_of(std::string_view bytes) {
  return data::parse_image_header(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size(), true);
}

}  // namespace

std::optional<ImageSize> read_image_size(std::string_view bytes) {
  const data::ImageHeader h = header_of(bytes);
  if (h.format.empty() || !h.error.empty()) return std::nullopt;
  return ImageSize{h.width, h.height, h.format};
}

cv::Mat decode_upload(std::string_view bytes, int64_t max_pixels) {
  if (bytes.empty()) throw ApiError(400, "image: the upload is empty (send the image's bytes as the body)");
  const data::ImageHeader h = header_of(bytes);
  if (h.format.empty())
    throw ApiError(400, "image: not a PNG, JPEG, BMP, WebP or GIF image (" + std::to_string(bytes.size()) +
                            " bytes received)");
  if (!h.error.empty()) throw ApiError(400, "image: " + h.error + " (header cut short or corrupt)");
  const std::string dims = std::to_string(h.width) + "x" + std::to_string(h.height);
  if (h.width <= 0 || h.height <= 0) throw ApiError(400, "image: the " + h.format + " header says " + dims);
  // Unsigned: a header's sides are below 2^32, so the product fits (in int64 it overflowed; fuzz_serve_request).
  constexpr int64_t kSideLimit = int64_t{1} << 32;
  const uint64_t pixels = h.width < kSideLimit && h.height < kSideLimit
                              ? static_cast<uint64_t>(h.width) * static_cast<uint64_t>(h.height)
                              : UINT64_MAX;
  if (pixels > static_cast<uint64_t>(std::max<int64_t>(max_pixels, 0)))
    throw ApiError(413, "image: " + dims + " = " + std::to_string(pixels) + " pixels is over the limit of " +
                            std::to_string(max_pixels) + " (--max-pixels)");
  cv::Mat img;
  try {
    const cv::Mat buf(1, static_cast<int>(bytes.size()), CV_8U, const_cast<char*>(bytes.data()));
    img = cv::imdecode(buf, cv::IMREAD_COLOR);
  } catch (const cv::Exception& e) {
    throw ApiError(400, "image: cannot decode the " + h.format + " image (" + dims + "): " + e.err);
  }
  if (img.empty()) throw ApiError(400, "image: cannot decode the " + h.format + " image (" + dims + "): corrupt or truncated");
  return img;
}

}  // namespace auxft::serve
