// serve/ pieces on their own: the name rule, the image LRU, the image size
// read from headers before decoding (against OpenCV's own encoders) and the
// limits of decode_upload.
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "serve/image_cache.h"
#include "serve/json_errors.h"
#include "serve/names.h"
#include "serve/upload_image.h"

namespace {

using namespace auxft::serve;

TEST(ServeNames, AcceptsOrdinaryNamesAndRefusesHostileOnes) {
  for (const std::string& ok : std::vector<std::string>{"my mug", "a", "Caf\xc3\xa9 cr\xc3\xa8me", "mug #2 (blue)", std::string(64, 'x'), "\xf0\x9f\x98\x80"})
    EXPECT_EQ(name_problem(ok), "") << ok;
  const std::vector<std::pair<std::string, std::string>> bad = {
      {"", "empty"},          {std::string(65, 'x'), "at most 64"}, {" a", "space"},    {"a ", "space"},
      {"a/b", "'/'"},         {"a\\b", "'/'"},                      {"..", ""},         {"a\tb", "control"},
      {"a\x7f", "control"},   {"a\xc2\x85", "control"},             {"\xff", "UTF-8"},  {"\xc0\x80", "UTF-8"},
      {"\xed\xa0\x80", "UTF-8"}, {"\xe2\x82", "UTF-8"},             {"\xf4\x90\x80\x80", "UTF-8"}};
  for (const auto& [name, rule] : bad) {
    if (rule.empty()) continue;  // ".." is a fine name: names are never paths
    const std::string why = name_problem(name);
    EXPECT_NE(why.find(rule), std::string::npos) << "'" << name << "': '" << why << "'";
  }
  EXPECT_EQ(name_problem(".."), "");
  try {
    check_name("a\nb", "name");
    ADD_FAILURE() << "no throw";
  } catch (const ApiError& e) {
    EXPECT_EQ(e.status, 400);
    EXPECT_EQ(std::string(e.what()), "name: a name must not contain control characters (got \"a\\x0Ab\")");
  }
}

TEST(ServeImageCache, KeepsTheMostRecentlyUsed) {
  ImageCache cache(2);
  const cv::Mat a(1, 1, CV_8UC3, cv::Scalar(1)), b(1, 1, CV_8UC3, cv::Scalar(2)), c(1, 1, CV_8UC3, cv::Scalar(3));
  const std::string ia = cache.put(a), ib = cache.put(b);
  EXPECT_EQ(ia.size(), 16u);
  EXPECT_NE(ia, ib);
  ASSERT_TRUE(cache.get(ia));  // a is now the most recent: b goes first
  const std::string ic = cache.put(c);
  EXPECT_EQ(cache.size(), 2u);
  EXPECT_FALSE(cache.get(ib));
  ASSERT_TRUE(cache.get(ia));
  EXPECT_EQ(cache.get(ia)->at<cv::Vec3b>(0, 0)[0], 1);
  EXPECT_EQ(cache.get(ic)->at<cv::Vec3b>(0, 0)[0], 3);
  EXPECT_FALSE(cache.get("0000000000000000"));
}

std::string encoded(const cv::Mat& img, const std::string& ext, std::vector<int> params = {}) {
  std::vector<uchar> buf;
  EXPECT_TRUE(cv::imencode(ext, img, buf, params)) << ext;
  return std::string(buf.begin(), buf.end());
}

TEST(ServeUploadImage, ReadsTheSizeOfEveryAcceptedFormatFromItsHeader) {
  const cv::Mat img(23, 37, CV_8UC3, cv::Scalar(10, 200, 30));
  const std::vector<std::pair<std::string, std::string>> cases = {
      {".png", "png"}, {".jpg", "jpeg"}, {".bmp", "bmp"}, {".webp", "webp"}};
  for (const auto& [ext, format] : cases) {
    const std::string bytes = encoded(img, ext);
    const auto size = read_image_size(bytes);
    ASSERT_TRUE(size) << ext;
    EXPECT_EQ(size->width, 37) << ext;
    EXPECT_EQ(size->height, 23) << ext;
    EXPECT_EQ(size->format, format);
    const cv::Mat back = decode_upload(bytes, 37 * 23);  // exactly at the limit
    EXPECT_EQ(back.cols, 37);
    EXPECT_EQ(back.rows, 23);
  }
  // Lossless WebP (VP8L) and a progressive JPEG (SOF2) too.
  const auto lossless = read_image_size(encoded(img, ".webp", {cv::IMWRITE_WEBP_QUALITY, 101}));
  ASSERT_TRUE(lossless);
  EXPECT_EQ(lossless->width, 37);
  EXPECT_EQ(lossless->height, 23);
  const auto progressive = read_image_size(encoded(img, ".jpg", {cv::IMWRITE_JPEG_PROGRESSIVE, 1}));
  ASSERT_TRUE(progressive);
  EXPECT_EQ(progressive->width, 37);
  EXPECT_EQ(progressive->height, 23);
}

TEST(ServeUploadImage, RefusesOverTheLimitUnknownAndCorruptBytes) {
  const cv::Mat img(23, 37, CV_8UC3, cv::Scalar(10, 200, 30));
  auto status_of = [](const std::string& bytes, int64_t limit) {
    try {
      decode_upload(bytes, limit);
      return 200;
    } catch (const ApiError& e) {
      return e.status;
    }
  };
  EXPECT_EQ(status_of(encoded(img, ".png"), 37 * 23 - 1), 413);
  EXPECT_EQ(status_of(encoded(img, ".jpg"), 100), 413);
  EXPECT_EQ(status_of(encoded(img, ".tiff"), 1 << 20), 400);  // not a format read before decoding
  EXPECT_EQ(status_of(std::string("GIF89a\x10\x00\x10\x00....", 14), 1 << 20), 400);  // a header, but no pixels
  EXPECT_EQ(status_of("", 1 << 20), 400);
  const std::string png = encoded(img, ".png");
  EXPECT_EQ(status_of(png.substr(0, png.size() / 2), 1 << 20), 400);
  EXPECT_FALSE(read_image_size(std::string("\xFF\xD8\xFF\xDA", 4)));  // scan data before any frame header
}

}  // namespace
