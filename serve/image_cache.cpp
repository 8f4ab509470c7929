// LRU of decoded uploads (see image_cache.h).
#include "serve/image_cache.h"

#include <cstdio>

namespace auxft::serve {

std::string ImageCache::new_id() {
  for (;;) {
    char id[17];
    std::snprintf(id, sizeof id, "%016llx", static_cast<unsigned long long>(rng_()));
    bool taken = false;
    for (const auto& e : entries_) taken = taken || e.first == id;
    if (!taken) return id;
  }
}

std::string ImageCache::put(cv::Mat image) {
  const std::lock_guard lock(mutex_);
  std::string id = new_id();
  entries_.emplace_front(id, std::move(image));
  while (entries_.size() > capacity_) entries_.pop_back();
  return id;
}

std::optional<cv::Mat> ImageCache::get(const std::string& id) {
  const std::lock_guard lock(mutex_);
  for (auto it = entries_.begin(); it != entries_.end(); ++it)
    if (it->first == id) {
      entries_.splice(entries_.begin(), entries_, it);  // now the most recent
      return entries_.front().second;
    }
  return std::nullopt;
}

size_t ImageCache::size() const {
  const std::lock_guard lock(mutex_);
  return entries_.size();
}

}  // namespace auxft::serve
