// An uploaded image (the raw body, or the "image" part of a multipart form)
// -> decoded BGR pixels, with the server's limits applied BEFORE decoding:
// the width and height come from the file's header (data/image_header.h:
// PNG IHDR, JPEG SOFn, BMP, WebP, GIF) and an image over max_pixels is
// refused (413) without allocating its pixels. Formats whose header data/
// does not read (TIFF, PPM, ...) are refused (400): OpenCV would size their
// buffers from headers nobody has checked.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include <opencv2/core.hpp>

namespace auxft::serve {

struct ImageSize {
  int64_t width = 0, height = 0;
  std::string format;  // "png", "jpeg", "bmp", "webp", "gif"
};

// The size from the header (data::parse_image_header), or nullopt when the
// bytes are not one of the formats above or their header is broken.
std::optional<ImageSize> read_image_size(std::string_view bytes);

// Decodes (cv::imdecode, IMREAD_COLOR: EXIF orientation applied). Throws
// ApiError 400 (empty, not an image, a broken header, corrupt pixels) or 413
// (over max_pixels).
cv::Mat decode_upload(std::string_view bytes, int64_t max_pixels);

}  // namespace auxft::serve
