// Scene composition for the synthetic benchmark: a cluttered background,
// optional posters (depictions: flat pictures of objects, flagged like
// OpenImages' IsDepiction), objects placed with random scale, rotation and
// position (partly outside the frame = truncated), a bounded amount of
// occlusion between them, foreground occluders, then light/dark lighting with
// an illumination gradient and sensor noise. Everything is drawn from the
// Generator passed in, so a scene is a pure function of its seed.
#pragma once

#include <opencv2/core.hpp>

#include <vector>

#include "core/random.h"
#include "datasets/synth_world_v2.h"

namespace auxft::datasets::synth {

enum class Lighting { kNormal, kLight, kDark };

struct ObjectRequest {
  int cls = 0;        // index into synth_classes()
  int instance = 0;   // instance id (appearance)
  int fine = -1;      // fine label (personalization sets), -1 otherwise
  int display = 0;    // which of the class's display names the CSV row uses
};

struct SceneSpec {
  World world = World::kV1;        // which appearance model draws the instances
  int width = 448, height = 336;
  std::vector<ObjectRequest> objects;
  int posters = 0;                 // depictions (each holds one random object)
  double min_size = 0.18, max_size = 0.5;  // object height / min(width, height)
  double max_rotation_deg = 30;
  double max_outside = 0.25;       // fraction of an object allowed outside the frame
  double max_covered = 0.45;       // a new object may hide at most this much of an older one
  int clutter_min = 12, clutter_max = 40;
  int occluders_max = 2;           // small foreground shapes drawn over objects
};

struct PlacedObject {
  ObjectRequest req;
  cv::Rect2d box;                  // pixel xyxy as (x, y, w, h), clipped to the image
  bool depiction = false;
  bool occluded = false;           // < 90% of its pixels visible
  bool truncated = false;          // cut by the image border
};

struct Scene {
  cv::Mat image;                   // CV_8UC3 BGR, before lighting
  std::vector<PlacedObject> objects;  // requests that could be placed, then depictions
};

// Composes the scene; `seed` is the appearance seed (instance colours).
// Requests that find no position after a few tries are dropped.
Scene compose_scene(const SceneSpec& spec, uint64_t seed, Generator& g);

// Applies global gain/bias (light: brighter, dark: 0.28-0.5 gain and a
// gamma), a linear illumination gradient, a colour tint and Gaussian noise
// (stronger in the dark), in place.
void apply_lighting(cv::Mat& bgr, Lighting light, Generator& g);

}  // namespace auxft::datasets::synth
