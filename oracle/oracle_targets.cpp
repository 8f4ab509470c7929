#include "oracle/oracle_targets.h"

#include <memory>
#include <stdexcept>

#include "data/transforms.h"
#include "oracle/oracle_cache.h"

namespace auxft::oracle {

data::OracleFn make_oracle_targets(const std::string& cache_dir, const data::YoloDataset& ds, const std::string& split,
                                   int64_t imgsz) {
  auto cache = std::make_shared<OracleCache>(OracleCache::open(cache_dir));
  if (cache->config().imgsz != imgsz)
    throw std::runtime_error("train: oracle cache " + cache_dir + " was computed at imgsz " +
                             std::to_string(cache->config().imgsz) + ", training runs at " + std::to_string(imgsz));
  // Fail before the first epoch, naming the first image the cache lacks.
  for (const data::Sample& s : ds.samples())
    if (!cache->contains(s.image))
      throw std::runtime_error("train: oracle cache " + cache_dir + " has no entry for " + s.image + " (split '" + split +
                               "'); run `auxft cache-oracle` on this data first");
  // The cached target is the un-augmented image's; a mirrored image gets the mirrored map.
  return [cache](int64_t, const data::Sample& s, bool flipped) {
    Tensor t = cache->get(s.image, false, true);
    return flipped ? data::hflip_target(t) : t;
  };
}

}  // namespace auxft::oracle
