// data/image_header.h: image dimensions read from the header before decoding.
// Crafted headers (a PNG claiming 100000 x 100000 with a correct CRC, a JPEG
// SOF0 claiming 65500 x 65500) are refused by the pixel limit, naming the
// file, before cv::imread is called; real files' header sizes equal what
// OpenCV decodes; truncated headers are named as such.
#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "data/image.h"
#include "data/image_check.h"
#include "data/image_header.h"
#include "tests/support/temp_dirs.h"

namespace {

namespace fs = std::filesystem;
using auxft::data::ImageHeader;
using Bytes = std::vector<uint8_t>;

fs::path dir() { return auxft::testing::process_temp_dir("auxft_image_header"); }

uint32_t crc32(const uint8_t* p, size_t n) {  // the PNG chunk CRC (ISO 3309), bit by bit
  uint32_t c = 0xFFFFFFFFu;
  for (size_t i = 0; i < n; ++i) {
    c ^= p[i];
    for (int k = 0; k < 8; ++k) c = (c >> 1) ^ (0xEDB88320u & (0u - (c & 1u)));
  }
  return ~c;
}

void put_be32(Bytes& b, uint32_t v) {
  for (int s = 24; s >= 0; s -= 8) b.push_back(static_cast<uint8_t>(v >> s));
}

void png_chunk(Bytes& b, const char* type, const Bytes& data) {
  put_be32(b, static_cast<uint32_t>(data.size()));
  const size_t start = b.size();
  b.insert(b.end(), type, type + 4);
  b.insert(b.end(), data.begin(), data.end());
  put_be32(b, crc32(b.data() + start, b.size() - start));
}

// Signature, IHDR (8-bit RGB) with a correct CRC, IEND: a header any PNG reader accepts.
Bytes png_claiming(uint32_t w, uint32_t h) {
  Bytes b = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1A, '\n'};
  Bytes ihdr;
  put_be32(ihdr, w);
  put_be32(ihdr, h);
  ihdr.insert(ihdr.end(), {8, 2, 0, 0, 0});
  png_chunk(b, "IHDR", ihdr);
  png_chunk(b, "IEND", {});
  return b;
}

// SOI, a JFIF APP0 segment, SOF0 (8-bit, 3 components) of h x w, EOI.
Bytes jpeg_claiming(uint16_t w, uint16_t h) {
  Bytes b = {0xFF, 0xD8, 0xFF, 0xE0, 0, 16, 'J', 'F', 'I', 'F', 0, 1, 1, 0, 0, 1, 0, 1, 0, 0};
  b.insert(b.end(), {0xFF, 0xC0, 0, 17, 8, static_cast<uint8_t>(h >> 8), static_cast<uint8_t>(h),
                     static_cast<uint8_t>(w >> 8), static_cast<uint8_t>(w), 3, 1, 0x11, 0, 2, 0x11, 1, 3, 0x11, 1});
  b.insert(b.end(), {0xFF, 0xD9});
  return b;
}

fs::path write_bytes(const std::string& name, const Bytes& b) {
  const fs::path p = dir() / name;
  std::ofstream(p, std::ios::binary).write(reinterpret_cast<const char*>(b.data()), static_cast<std::streamsize>(b.size()));
  return p;
}

std::string read_image_error(const fs::path& p) {
  try {
    auxft::data::read_image(p.string());
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

// Sets AUXFT_MAX_IMAGE_PIXELS for one scope.
struct PixelLimitEnv {
  explicit PixelLimitEnv(const char* v) { ::setenv("AUXFT_MAX_IMAGE_PIXELS", v, 1); }
  ~PixelLimitEnv() { ::unsetenv("AUXFT_MAX_IMAGE_PIXELS"); }
};

TEST(ImageHeader, CraftedPngClaimingHugeSizeIsRefusedBeforeDecoding) {
  const fs::path p = write_bytes("huge.png", png_claiming(100000, 100000));
  const ImageHeader h = auxft::data::read_image_header(p.string());
  EXPECT_EQ(h.format, "png");
  EXPECT_EQ(h.width, 100000);
  EXPECT_EQ(h.height, 100000);
  const std::string err = read_image_error(p);
  EXPECT_EQ(err, "cannot read image '" + p.string() +
                     "': the png header claims 100000x100000 (10000000000 pixels), which exceeds the limit of "
                     "178956970 pixels (AUXFT_MAX_IMAGE_PIXELS)");
  EXPECT_NE(auxft::data::check_image_file(p.string()).find("exceeds the limit of 178956970 pixels"), std::string::npos);
}

TEST(ImageHeader, CraftedJpegSof0ClaimingHugeSizeIsRefused) {
  const fs::path p = write_bytes("huge.jpg", jpeg_claiming(65500, 65500));
  const ImageHeader h = auxft::data::read_image_header(p.string());
  EXPECT_EQ(h.format, "jpeg");
  EXPECT_EQ(h.width, 65500);
  EXPECT_EQ(h.height, 65500);
  EXPECT_NE(read_image_error(p).find("'" + p.string() + "': the jpeg header claims 65500x65500 (4290250000 pixels)"),
            std::string::npos);
  const Bytes b = jpeg_claiming(65500, 40000);
  try {
    auxft::data::check_encoded_image_pixels(b.data(), b.size(), "upload 'cat.jpg'");
    ADD_FAILURE() << "not refused";
  } catch (const std::runtime_error& e) {
    EXPECT_EQ(std::string(e.what()), "upload 'cat.jpg': the jpeg header claims 65500x40000 (2620000000 pixels), which "
                                     "exceeds the limit of 178956970 pixels (AUXFT_MAX_IMAGE_PIXELS)");
  }
}

// The header's size equals the decoded size for every format OpenCV writes here.
TEST(ImageHeader, RealFilesHeaderSizesMatchTheDecoder) {
  const cv::Mat img(37, 53, CV_8UC3, cv::Scalar(10, 120, 230));
  for (const char* ext : {".png", ".jpg", ".bmp", ".webp"}) {
    if (!cv::haveImageWriter(std::string("x") + ext)) continue;
    SCOPED_TRACE(ext);
    const fs::path p = dir() / (std::string("real") + ext);
    ASSERT_TRUE(cv::imwrite(p.string(), img));
    const ImageHeader h = auxft::data::read_image_header(p.string());
    const cv::Mat back = auxft::data::read_image(p.string());
    EXPECT_TRUE(h.error.empty()) << h.error;
    EXPECT_EQ(h.width, back.cols);
    EXPECT_EQ(h.height, back.rows);
    EXPECT_EQ(h.width, 53);
  }
}

TEST(ImageHeader, TheLimitIsConfigurableAndZeroDisablesIt) {
  const fs::path p = dir() / "small.png";
  ASSERT_TRUE(cv::imwrite(p.string(), cv::Mat(100, 200, CV_8UC3, cv::Scalar(1, 2, 3))));
  {
    PixelLimitEnv env("19999");
    EXPECT_NE(read_image_error(p).find("claims 200x100 (20000 pixels), which exceeds the limit of 19999 pixels"),
              std::string::npos);
  }
  {
    PixelLimitEnv env("20000");
    EXPECT_EQ(read_image_error(p), "");
  }
  {
    PixelLimitEnv env("0");
    EXPECT_EQ(auxft::data::image_pixels_error({"png", 100000, 100000, {}}, 0, auxft::data::max_image_pixels()), "");
  }
  {
    PixelLimitEnv env("lots");
    try {
      auxft::data::max_image_pixels();
      ADD_FAILURE() << "not refused";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find("AUXFT_MAX_IMAGE_PIXELS: 'lots' is not an integer"), std::string::npos)
          << e.what();
    }
  }
}

TEST(ImageHeader, TruncatedAndEmptyHeadersAreNamed) {
  Bytes png = png_claiming(10, 10);
  png.resize(16);  // the signature and half the IHDR chunk
  EXPECT_EQ(auxft::data::parse_image_header(png.data(), png.size(), true).error, "truncated PNG header");
  const fs::path p = write_bytes("cut.png", png);
  EXPECT_EQ(read_image_error(p), "cannot read image '" + p.string() + "': truncated PNG header");

  Bytes jpeg = jpeg_claiming(10, 10);
  jpeg.resize(20);  // SOI and APP0 only: no frame header
  EXPECT_EQ(auxft::data::parse_image_header(jpeg.data(), jpeg.size(), true).error,
            "truncated JPEG header (no frame header)");
  const Bytes zero = png_claiming(0, 10);
  EXPECT_EQ(auxft::data::image_pixels_error(auxft::data::parse_image_header(zero.data(), zero.size(), true), 0, 100),
            "the png header claims an empty image (0x10)");
}

TEST(ImageHeader, UnknownFormatsFallBackToTheFileSize) {
  const ImageHeader unknown;  // e.g. a TIFF: its size is not read before decoding
  EXPECT_EQ(auxft::data::image_pixels_error(unknown, 400, 100), "");
  EXPECT_EQ(auxft::data::image_pixels_error(unknown, 404, 100),
            "a file of 404 bytes in a format whose size is not read before decoding exceeds the limit of 100 pixels "
            "(AUXFT_MAX_IMAGE_PIXELS)");
}

}  // namespace
