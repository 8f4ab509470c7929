// The last decoded uploads of `auxft serve`, by image_id, so that an enroll
// can name the image a detect call returned instead of uploading it again.
// In memory only, least recently used out first, thread-safe. The ids are 16
// hex digits from a random 64-bit number: a client learns one only from a
// detect answer.
#pragma once

#include <list>
#include <mutex>
#include <optional>
#include <random>
#include <string>
#include <utility>

#include <opencv2/core.hpp>

namespace auxft::serve {

class ImageCache {
 public:
  explicit ImageCache(size_t capacity = 16) : capacity_(capacity) {}

  // Keeps the image (evicting the least recently used past capacity); returns its id.
  std::string put(cv::Mat image);
  // The image of that id (now the most recently used), or nullopt.
  std::optional<cv::Mat> get(const std::string& id);
  size_t size() const;

 private:
  std::string new_id();
  size_t capacity_;
  mutable std::mutex mutex_;
  std::list<std::pair<std::string, cv::Mat>> entries_;  // most recent first
  std::mt19937_64 rng_{std::random_device{}()};
};

}  // namespace auxft::serve
