#include "oracle/oracle_targets.h"

#include <memory>
#include <stdexcept>

#include "oracle/builtin_mirror.h"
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
  // The cached target is the un-augmented image's: a mirrored image gets the
  // target of the mirrored image, which only the built-in oracle's is known exactly.
  const bool mirrors = has_exact_mirror(cache->config().oracle);
  return [cache, mirrors](int64_t, const data::Sample& s, bool flipped) {
    Tensor t = cache->get(s.image, false, true);
    if (!flipped) return t;
    if (!mirrors)
      throw std::logic_error("train: " + s.image + " was mirrored, but the cached " + cache->config().oracle.name +
                             " targets of " + cache->dir() + " have no exact mirror (the flip must be off)");
    return builtin_mirror().mirror(t);
  };
}

}  // namespace auxft::oracle
