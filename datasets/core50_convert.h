// `auxft data core50 --src RAW --out DIR`: the CORe50 download as the layout
// personalize::EvalSet reads for CORe50 (docs/data.md "Real datasets").
//
// Raw:    core50_350x350.zip extracted: RAW/core50_350x350/sN/oM/C_SS_OO_FFF.png
//         (or RAW = the core50_350x350 folder itself; depth frames D_* and
//         other files are ignored), and bbox.zip extracted:
//         BBOX/sN/CropC_oM.txt (M plain or zero-padded) with one line per
//         frame "Color<FFF>: xmin ymin xmax ymax", pixel corners inclusive,
//         in the 350x350 frame. BBOX = --bbox, else RAW/bbox, else the
//         folder next to core50_350x350.
// Output: DIR/train/images/C_SS_OO_FFF.png (linked or copied),
//         DIR/train/labels/C_SS_OO_FFF.txt (fine id = M - 1, the box clipped
//         to the image: [max(xmin, 0), min(xmax + 1, W))),
//         DIR/episodes_{S}shot.json per S of `shots`, DIR/data.yaml.
//
// Episodes: per episode and object, S support frames and `queries` query
// frames (0 = all the others) drawn from all its kept frames with
// convert_common.h's seeded draw.
//
// A frame without a box line, or whose box lies outside the image, is
// skipped and counted. A malformed box line is a DataError "file:line: ..."
// naming the bad text; a missing box file, a frame name that does not match
// its folder, or a non-PNG frame names the file too. Everything is read and
// checked before the output is touched.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "data/files.h"
#include "datasets/convert_common.h"

namespace auxft::datasets {

struct Core50ConvertOptions {
  std::string src, out;
  std::string bbox;               // bbox folder; empty = searched (above)
  std::string meta;               // meta yaml; empty = data/tables/core50.yaml
  std::vector<int> sessions;      // empty = every sN present
  int frame_step = 1;             // keep every K-th frame of an object's session (in frame order)
  int max_frames = 0;             // then at most N per object and session (0 = all)
  std::vector<int> shots = {1, 5};
  int episodes = 100;
  int queries = 10;               // query frames per object and episode (0 = all the rest)
  uint64_t seed = 0;
  data::PlaceMode place = data::PlaceMode::kAuto;
  bool replace = false;
  bool quiet = false;
};

struct Core50ConvertReport {
  std::string out;
  int sessions = 0, objects = 0;
  int64_t frames = 0;                 // written
  int64_t no_box = 0, box_outside = 0;  // skipped
  std::vector<std::string> skipped_examples;  // the first few skipped frames
  ConvertWriteStats write;
};

Core50ConvertReport convert_core50(const Core50ConvertOptions& opt);
std::string format_report(const Core50ConvertReport& r);

}  // namespace auxft::datasets
