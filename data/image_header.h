// Image dimensions read from the file header, checked BEFORE any decode
// allocates the pixels (issue 15): a 2 KB PNG whose IHDR claims 100000 x
// 100000 would otherwise make cv::imread ask for 30 GB. One check for every
// decode path (data::read_image, data::check_image_file, the oracle cache,
// the converters, the serve uploads via check_encoded_image_pixels).
//
// Formats read: PNG (IHDR), JPEG (the first SOFn frame header, skipping
// APPn/EXIF segments), BMP, WebP (VP8, VP8L, VP8X) and GIF. Any other format
// OpenCV decodes (TIFF, PPM, ...) falls back to a file-size check: more than
// 4 bytes per allowed pixel is refused, the rest goes to OpenCV (whose own
// OPENCV_IO_MAX_IMAGE_PIXELS bound, 2^30, stays the backstop).
//
// The pixel limit is AUXFT_MAX_IMAGE_PIXELS (default 178956970, Pillow's
// DecompressionBombError threshold: 2 x its MAX_IMAGE_PIXELS, about a
// 13377 x 13377 image, 537 MB as 8-bit BGR); 0 disables the check.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

namespace auxft::data {

inline constexpr int64_t kDefaultMaxImagePixels = 178956970;

struct ImageHeader {
  std::string format;  // "png", "jpeg", "bmp", "webp", "gif"; empty: not one of those
  int64_t width = 0, height = 0;
  std::string error;   // a recognised format whose header is broken ("truncated PNG header", ...)
};

// The header of an encoded image in memory (the first bytes suffice).
// complete: bytes is the whole file, so a JPEG without a frame header is an error, not "read further".
ImageHeader parse_image_header(const uint8_t* bytes, size_t size, bool complete);

// The header of an image file (reads at most its first 1 MiB). Throws
// std::runtime_error("cannot read image '<path>': ...") when it cannot be opened.
ImageHeader read_image_header(const std::string& path);

// AUXFT_MAX_IMAGE_PIXELS, else kDefaultMaxImagePixels. Throws
// std::invalid_argument naming the variable when it is not a non-negative integer.
int64_t max_image_pixels();

// Empty when the image may be decoded, else the reason, e.g.
//   "100000x100000 (10000000000 pixels) exceeds the limit of 178956970 pixels (AUXFT_MAX_IMAGE_PIXELS)".
// file_size is used only when the header is of no known format.
std::string image_pixels_error(const ImageHeader& header, uint64_t file_size, int64_t limit);

// read_image_header + image_pixels_error; throws std::runtime_error
// "cannot read image '<path>': <reason>" when refused.
void check_image_pixels(const std::string& path, int64_t limit = max_image_pixels());

// The same for an encoded image in memory (an upload); throws
// std::runtime_error("<what>: <reason>").
void check_encoded_image_pixels(const uint8_t* bytes, size_t size, const std::string& what,
                                int64_t limit = max_image_pixels());

}  // namespace auxft::data
