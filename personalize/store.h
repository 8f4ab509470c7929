// The personal prototype store of `auxft personalize`: one JSON file holding,
// per enrolled instance, its name, fine id, coarse class and the running mean
// of its DDFP vectors. Enrolling an instance adds to it; the detector is
// never retrained.
//
//   {"format": "auxft-prototypes-1", "model_sha256": "...", "features": "auxft",
//    "pool": "mean", "dim": 384,
//    "instances": [{"name": "my mug", "fine": 0, "coarse": 3, "coarse_name": "mug",
//                   "count": 2, "enrolled": "2025-01-31T09:12:03Z", "updated": "...",
//                   "mean": [ ... dim floats ... ]}, ...]}
// ("enrolled" / "updated": UTC, first and last enrolment; optional, older
// stores lack them.)
//
// save() writes <path>.tmp.<pid> then renames it over path (atomic on POSIX:
// a reader sees the old or the new file, never half of one). load() validates
// everything and throws StoreError naming the file and the first problem.
//
// Writers: update_store() is the one read-modify-write of the store (what
// `personalize enroll` runs). It holds an exclusive flock(2) on the sidecar
// "<store>.lock" from before the load until after the rename, so concurrent
// enrolments are serialised and none is lost. The lock is on a sidecar, not
// on the store, because the rename replaces the store's inode: a lock on the
// old inode would not exclude a writer that opened the new one. The sidecar
// is left in place (removing it would reopen that race). Readers need no
// lock: the rename is atomic.
//
// Bounds (checked by load() and enroll(), so no arithmetic on them overflows):
// fine ids in [0, kMaxFine), counts in [1, kMaxCount], coarse ids in int range;
// and by load() alone: the file at most kMaxStoreBytes, at most kMaxFine
// instances, dim in [1, kMaxDim] (0 only without instances), names of at
// most kMaxNameBytes bytes without control characters (enroll and rename
// refuse such names too, so that no store is saved that cannot be loaded).
#pragma once

#include <cstdint>
#include <functional>
#include <stdexcept>
#include <string>
#include <vector>

#include "personalize/fewshot.h"

namespace auxft::personalize {

struct StoreError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

struct StoreInstance {
  std::string name;
  int fine = 0;
  int coarse = 0;
  std::string coarse_name;
  int64_t count = 0;
  std::string enrolled, updated;  // UTC ISO 8601, empty when not stored
  std::vector<float> mean;
};

// Now as "YYYY-MM-DDTHH:MM:SSZ" (UTC).
std::string utc_timestamp();

class PrototypeStore {
 public:
  static constexpr const char* kFormat = "auxft-prototypes-1";
  // Far above any personal store; small enough that the class id
  // nc + fine and the fallback's summed counts (kMaxFine * kMaxCount = 2^60)
  // fit their integer types.
  static constexpr int kMaxFine = 1 << 20;
  static constexpr int64_t kMaxCount = int64_t{1} << 40;
  // Bounds load() checks before anything is sized by the file (issue 15):
  // the file itself, the vector length, an instance name (which is printed
  // in logs and drawn on images, so it holds no control characters either).
  static constexpr uint64_t kMaxStoreBytes = uint64_t{256} << 20;
  static constexpr int64_t kMaxDim = 65536;
  static constexpr size_t kMaxNameBytes = 256;
  std::string model_sha256;  // of the model file the vectors came from
  std::string features = "auxft";
  std::string pool = "mean";
  int64_t dim = 0;
  std::vector<StoreInstance> instances;

  // Adds one vector to the instance `name` (running mean), creating it with
  // the next fine id when new. Throws StoreError on a dimension mismatch, a
  // non-finite vector, an existing name enrolled under another coarse class,
  // an instance already at kMaxCount vectors, or no fine id left (kMaxFine).
  // The store is unchanged when it throws.
  const StoreInstance& enroll(const std::string& name, int coarse, const std::string& coarse_name,
                              const std::vector<float>& v);
  // The instances as learner prototypes (fine ones; fallback centroids are
  // rebuilt as count-weighted means per coarse class when with_fallback).
  std::vector<Prototype> prototypes(bool with_fallback) const;
  const StoreInstance* find_fine(int fine) const;
  const StoreInstance* find(const std::string& name) const;
  // Drops the instance `name` (the others keep their fine ids). Throws
  // StoreError listing the instances when there is none of that name.
  void remove(const std::string& name);
  // Renames `from` to `to`. Throws StoreError when `from` is missing, `to`
  // is empty or already taken.
  void rename(const std::string& from, const std::string& to);

  void save(const std::string& path) const;
  static PrototypeStore load(const std::string& path);
};

// An exclusive flock(2) on "<store_path>.lock" (created, with its folder,
// when missing), held for the object's lifetime. Blocks until it is free.
class StoreLock {
 public:
  explicit StoreLock(const std::string& store_path);
  ~StoreLock();
  StoreLock(const StoreLock&) = delete;
  StoreLock& operator=(const StoreLock&) = delete;

 private:
  int fd_ = -1;
};

// The store's read-modify-write under its StoreLock: loads `path` (an empty
// store when the file does not exist), runs `update` on it, saves it
// atomically and returns it. When load or update throws, the file is left as
// it was; a StoreError from update is rethrown with the path in front.
PrototypeStore update_store(const std::string& path, const std::function<void(PrototypeStore&)>& update);

}  // namespace auxft::personalize
