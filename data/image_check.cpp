#include "data/image_check.h"

#include <algorithm>
#include <array>
#include <cstdint>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <vector>

#include "data/image_header.h"

namespace auxft::data {

namespace {

bool read_head_tail(const std::string& path, std::array<uint8_t, 16>& head, std::array<uint8_t, 16>& tail,
                    std::streamoff& size) {
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  if (!in) return false;
  size = in.tellg();
  head.fill(0);
  tail.fill(0);
  if (size <= 0) return true;
  const std::streamoff n = std::min<std::streamoff>(16, size);
  in.seekg(0);
  in.read(reinterpret_cast<char*>(head.data()), n);
  in.seekg(size - n);
  in.read(reinterpret_cast<char*>(tail.data() + (16 - n)), n);
  return static_cast<bool>(in);
}

}  // namespace

std::string check_image_file(const std::string& path, bool full_decode) {
  std::array<uint8_t, 16> head{}, tail{};
  std::streamoff size = 0;
  if (!read_head_tail(path, head, tail, size)) return "cannot open file";
  if (size == 0) return "empty file";
  const bool jpeg = head[0] == 0xFF && head[1] == 0xD8;
  const bool png = head[0] == 0x89 && head[1] == 'P' && head[2] == 'N' && head[3] == 'G';
  if (jpeg) {
    // The last two bytes must be the EOI marker FF D9. Some writers pad the
    // file with zero bytes after it, so skip trailing zeros within the tail.
    int i = 15;
    while (i > 0 && tail[i] == 0x00) --i;
    if (!(i >= 1 && tail[i - 1] == 0xFF && tail[i] == 0xD9)) return "truncated JPEG (no end-of-image marker)";
  } else if (png) {
    // A PNG ends with the IEND chunk: "IEND" + 4 CRC bytes.
    if (!(tail[8] == 'I' && tail[9] == 'E' && tail[10] == 'N' && tail[11] == 'D'))
      return "truncated PNG (no IEND chunk)";
  }
  if (!cv::haveImageReader(path)) return "not an image format OpenCV can decode";
  const std::string pixels = image_pixels_error(read_image_header(path), static_cast<uint64_t>(size), max_image_pixels());
  if (!pixels.empty()) return pixels;  // before any decode allocates them (data/image_header.h)
  if (full_decode) {
    cv::Mat m = cv::imread(path, cv::IMREAD_COLOR);
    if (m.empty()) return "cannot decode image";
  }
  return {};
}

}  // namespace auxft::data
