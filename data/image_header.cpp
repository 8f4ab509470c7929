// Image dimensions from the header, before decoding (data/image_header.h).
#include "data/image_header.h"

#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <vector>

#include "util/parse.h"

namespace auxft::data {
namespace {

constexpr size_t kHeaderReadBytes = 1 << 20;  // JPEG EXIF/APPn segments before the frame header fit in it

uint32_t be16(const uint8_t* p) { return (uint32_t{p[0]} << 8) | p[1]; }
uint32_t be32(const uint8_t* p) { return (be16(p) << 16) | be16(p + 2); }
uint32_t le16(const uint8_t* p) { return uint32_t{p[0]} | (uint32_t{p[1]} << 8); }
uint32_t le24(const uint8_t* p) { return le16(p) | (uint32_t{p[2]} << 16); }
uint32_t le32(const uint8_t* p) { return le24(p) | (uint32_t{p[3]} << 24); }

ImageHeader sized(const char* format, int64_t w, int64_t h) { return {format, w, h, {}}; }
ImageHeader broken(const char* format, const std::string& why) { return {format, 0, 0, why}; }

ImageHeader png_header(const uint8_t* b, size_t n) {
  // 8-byte signature, then the IHDR chunk: length, "IHDR", width, height (big-endian).
  if (n < 24) return broken("png", "truncated PNG header");
  if (std::memcmp(b + 12, "IHDR", 4) != 0) return broken("png", "PNG without an IHDR chunk first");
  return sized("png", be32(b + 16), be32(b + 20));
}

bool is_jpeg_frame_marker(uint8_t m) {  // SOF0..SOF15 but DHT (C4), JPG (C8), DAC (CC)
  return m >= 0xC0 && m <= 0xCF && m != 0xC4 && m != 0xC8 && m != 0xCC;
}

ImageHeader jpeg_header(const uint8_t* b, size_t n, bool complete) {
  size_t i = 2;  // after SOI
  while (i + 1 < n) {
    if (b[i] != 0xFF) return broken("jpeg", "corrupt JPEG: no marker at byte " + std::to_string(i));
    const uint8_t m = b[i + 1];
    if (m == 0xFF) { ++i; continue; }  // fill byte
    i += 2;
    if (m == 0x01 || (m >= 0xD0 && m <= 0xD8)) continue;  // standalone markers: no length
    if (m == 0xD9 || m == 0xDA) return broken("jpeg", "corrupt JPEG: image data before any frame header (SOF)");
    if (i + 2 > n) break;
    const size_t len = be16(b + i);
    if (len < 2) return broken("jpeg", "corrupt JPEG: segment length " + std::to_string(len));
    if (is_jpeg_frame_marker(m)) {
      if (i + 7 > n) break;
      return sized("jpeg", be16(b + i + 5), be16(b + i + 3));  // precision, height, width
    }
    i += len;
  }
  if (complete || n < kHeaderReadBytes) return broken("jpeg", "truncated JPEG header (no frame header)");
  return {};  // the frame header lies beyond what was read: unknown, the size check applies
}

ImageHeader bmp_header(const uint8_t* b, size_t n) {
  if (n < 26) return broken("bmp", "truncated BMP header");
  if (le32(b + 14) == 12) return sized("bmp", le16(b + 18), le16(b + 20));  // BITMAPCOREHEADER
  const auto w = static_cast<int32_t>(le32(b + 18)), h = static_cast<int32_t>(le32(b + 22));
  return sized("bmp", std::abs(int64_t{w}), std::abs(int64_t{h}));  // height < 0: top-down rows
}

ImageHeader webp_header(const uint8_t* b, size_t n) {
  if (n < 30) return broken("webp", "truncated WebP header");
  if (std::memcmp(b + 12, "VP8X", 4) == 0) return sized("webp", le24(b + 24) + 1, le24(b + 27) + 1);
  if (std::memcmp(b + 12, "VP8L", 4) == 0) {
    const uint32_t bits = le32(b + 21);  // after the 0x2f signature: 14 bits width-1, 14 bits height-1
    return sized("webp", (bits & 0x3FFF) + 1, ((bits >> 14) & 0x3FFF) + 1);
  }
  if (std::memcmp(b + 12, "VP8 ", 4) == 0) return sized("webp", le16(b + 26) & 0x3FFF, le16(b + 28) & 0x3FFF);
  return broken("webp", "WebP without a VP8, VP8L or VP8X chunk");
}

}  // namespace

ImageHeader parse_image_header(const uint8_t* b, size_t n, bool complete) {
  static const uint8_t kPng[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1A, '\n'};
  if (n >= 8 && std::memcmp(b, kPng, 8) == 0) return png_header(b, n);
  if (n >= 3 && b[0] == 0xFF && b[1] == 0xD8 && b[2] == 0xFF) return jpeg_header(b, n, complete);
  if (n >= 2 && b[0] == 'B' && b[1] == 'M') return bmp_header(b, n);
  if (n >= 12 && std::memcmp(b, "RIFF", 4) == 0 && std::memcmp(b + 8, "WEBP", 4) == 0) return webp_header(b, n);
  if (n >= 6 && (std::memcmp(b, "GIF87a", 6) == 0 || std::memcmp(b, "GIF89a", 6) == 0))
    return n < 10 ? broken("gif", "truncated GIF header") : sized("gif", le16(b + 6), le16(b + 8));
  return {};
}

ImageHeader read_image_header(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error("cannot read image '" + path + "': cannot open the file");
  std::vector<uint8_t> head(kHeaderReadBytes);
  in.read(reinterpret_cast<char*>(head.data()), static_cast<std::streamsize>(head.size()));
  const auto got = static_cast<size_t>(in.gcount());
  return parse_image_header(head.data(), got, got < kHeaderReadBytes);
}

int64_t max_image_pixels() {
  const char* env = std::getenv("AUXFT_MAX_IMAGE_PIXELS");
  if (!env || !*env) return kDefaultMaxImagePixels;
  try {
    return util::parse_int64_in(env, 0, INT64_MAX, "AUXFT_MAX_IMAGE_PIXELS");
  } catch (const std::exception& e) {
    throw std::invalid_argument(std::string(e.what()) + " (a pixel count; 0 disables the limit)");
  }
}

std::string image_pixels_error(const ImageHeader& h, uint64_t file_size, int64_t limit) {
  if (!h.error.empty()) return h.error;
  const std::string rule = " exceeds the limit of " + std::to_string(limit) + " pixels (AUXFT_MAX_IMAGE_PIXELS)";
  if (h.format.empty()) {  // unknown format: at most 4 bytes per allowed pixel
    if (limit > 0 && file_size / 4 > static_cast<uint64_t>(limit))
      return "a file of " + std::to_string(file_size) + " bytes in a format whose size is not read before decoding" +
             rule;
    return {};
  }
  const std::string dims = std::to_string(h.width) + "x" + std::to_string(h.height);
  if (h.width <= 0 || h.height <= 0) return "the " + h.format + " header claims an empty image (" + dims + ")";
  if (limit > 0 && h.width * h.height > limit)  // both < 2^32: the product fits int64
    return "the " + h.format + " header claims " + dims + " (" + std::to_string(h.width * h.height) + " pixels), which" +
           rule;
  return {};
}

void check_image_pixels(const std::string& path, int64_t limit) {
  std::error_code ec;
  const uint64_t size = std::filesystem::file_size(path, ec);
  const std::string why = image_pixels_error(read_image_header(path), ec ? 0 : size, limit);
  if (!why.empty()) throw std::runtime_error("cannot read image '" + path + "': " + why);
}

void check_encoded_image_pixels(const uint8_t* bytes, size_t size, const std::string& what, int64_t limit) {
  const std::string why = image_pixels_error(parse_image_header(bytes, size, true), size, limit);
  if (!why.empty()) throw std::runtime_error(what + ": " + why);
}

}  // namespace auxft::data
