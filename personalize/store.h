// The personal prototype store of `auxft personalize`: one JSON file holding,
// per enrolled instance, its name, fine id, coarse class and the running mean
// of its DDFP vectors. Enrolling an instance adds to it; the detector is
// never retrained.
//
//   {"format": "auxft-prototypes-1", "model_sha256": "...", "features": "auxft",
//    "pool": "mean", "dim": 384,
//    "instances": [{"name": "my mug", "fine": 0, "coarse": 3, "coarse_name": "mug",
//                   "count": 2, "mean": [ ... dim floats ... ]}, ...]}
//
// save() writes <path>.tmp.<pid> then renames it over path (atomic on POSIX:
// a reader sees the old or the new file, never half of one). load() validates
// everything and throws StoreError naming the file and the first problem.
#pragma once

#include <cstdint>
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
  std::vector<float> mean;
};

class PrototypeStore {
 public:
  static constexpr const char* kFormat = "auxft-prototypes-1";
  std::string model_sha256;  // of the model file the vectors came from
  std::string features = "auxft";
  std::string pool = "mean";
  int64_t dim = 0;
  std::vector<StoreInstance> instances;

  // Adds one vector to the instance `name` (running mean), creating it with
  // the next fine id when new. Throws StoreError on a dimension mismatch, a
  // non-finite vector, or an existing name enrolled under another coarse class.
  const StoreInstance& enroll(const std::string& name, int coarse, const std::string& coarse_name,
                              const std::vector<float>& v);
  // The instances as learner prototypes (fine ones; fallback centroids are
  // rebuilt as count-weighted means per coarse class when with_fallback).
  std::vector<Prototype> prototypes(bool with_fallback) const;
  const StoreInstance* find_fine(int fine) const;

  void save(const std::string& path) const;
  static PrototypeStore load(const std::string& path);
};

}  // namespace auxft::personalize
