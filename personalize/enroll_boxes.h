// What `auxft personalize enroll` enrols, from its options: boxes on the
// image, each with the instance's name and (when known) its coarse class.
//
//   box     --box x0,y0,x1,y1 (image pixels); without --box and --labels the
//           whole image is the box (the image is a crop of the instance)
//   name    --name; with --labels the fine name of each box's class id from
//           --fine-names (a data.yaml: fine_names:, else names:). No name is
//           an error: there is no default name.
//   coarse  --coarse (a class id or a name of the model's classes); else,
//           with --labels, the yaml's idmap (fine -> coarse id) read through
//           its coarse_names onto the model's class of that name; else none
//           (the Personalizer takes the detector's class for the box).
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "personalize/ddfp.h"

namespace auxft::personalize {

struct EnrolOptions {
  std::string box;         // "x0,y0,x1,y1", or empty
  std::string name;        // or empty
  std::string labels;      // YOLO label file with fine class ids, or empty
  std::string fine_names;  // names yaml for labels, or empty
  std::string coarse;      // a class id or name, or empty
};

struct EnrolBox {
  PixelBox box;
  std::string name;
  std::optional<int> coarse;  // nullopt: the detector's class for the box
  std::string coarse_from;    // "--coarse", the yaml's path, or "" (the detector)
};

// "x0,y0,x1,y1" -> a box; throws std::invalid_argument naming --box and the bad value.
PixelBox parse_box(const std::string& s);

// --coarse: a class id in [0, names.size()) or one of names. Throws
// std::invalid_argument naming the value and listing the classes.
int parse_coarse(const std::string& value, const std::vector<std::string>& names);

// The boxes to enrol on an image_w x image_h image for a model of classes
// model_names (see above). Throws std::invalid_argument (a missing name, a
// bad box, a class id without a fine name, a coarse class the model lacks)
// or data::DataError (an unreadable label file or yaml), naming the file.
std::vector<EnrolBox> enrol_boxes(const EnrolOptions& o, int image_w, int image_h,
                                  const std::vector<std::string>& model_names);

}  // namespace auxft::personalize
