// `auxft data perseg --src RAW --out DIR`: the PerSeg download (PerSAM's
// Google-Drive zip) as the layout personalize::EvalSet reads for PerSeg
// (docs/data.md "Real datasets").
//
// Raw:    RAW/Images/<object>/NN.jpg + RAW/Annotations/<object>/NN.png (mask,
//         foreground = any channel != 0), one object per image. RAW may also
//         be the folder holding PerSeg/.
// Output: DIR/images/<object>_NN.jpg (the basenames must be unique: the
//         episodes match by basename), DIR/labels/<object>_NN.txt (one row:
//         the fine id and the tight box of the mask's nonzero pixels),
//         DIR/episodes.json, DIR/data.yaml (names, coarse_names, fine_names,
//         idmap of the meta).
//
// Fine id = the object's index in the meta's fine_names (the reference's
// perseg.yaml by default, so ids and idmap are the reference's); an object
// folder the meta does not list is skipped and reported. Episodes: per
// episode, `shots` support images per object drawn with convert_common.h's
// seeded draw, every other image of the object a query.
//
// Every input is read and checked before the output is touched: a missing
// Annotations folder or mask, an unreadable or empty mask, or a mask of
// another size than its image is a DataError naming the file.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "data/files.h"
#include "datasets/convert_common.h"

namespace auxft::datasets {

struct PerSegConvertOptions {
  std::string src, out;
  std::string meta;     // meta yaml; empty = data/tables/perseg.yaml
  int episodes = 100;   // the reference evaluates 100 episodes
  int shots = 1;        // support images per object and episode
  uint64_t seed = 0;
  int max_images = 0;   // per object, first N in name order (0 = all): small test sets
  data::PlaceMode place = data::PlaceMode::kAuto;
  bool replace = false;
  bool quiet = false;
};

struct PerSegConvertReport {
  std::string out;
  int objects = 0;
  int64_t images = 0;
  std::vector<std::string> skipped_objects;  // folders the meta does not list
  ConvertWriteStats write;
};

PerSegConvertReport convert_perseg(const PerSegConvertOptions& opt);
std::string format_report(const PerSegConvertReport& r);

}  // namespace auxft::datasets
