// Procedural objects for the synthetic benchmark (`auxft data synth`).
//
// Each coarse class has one fixed shape (bottle, mug, ball, book, alarm
// clock, phone), so the class is told apart by geometry. Instances of a class
// share the shape exactly and differ only in appearance: three colours and a
// texture pattern (solid, stripes, checker, dots, gradient, rings, blotches),
// all derived from (seed, class, instance id). This mirrors the AuXFT setting:
// the detector learns coarse classes, personalization must separate
// instances by colour/texture, which is what the oracle features describe.
//
// Objects are drawn upright on a canonical canvas (height kCanvasH) with a
// mask; the scene composer (synth_scene.h) scales, rotates and places them.
#pragma once

#include <opencv2/core.hpp>

#include <cstdint>
#include <string>
#include <vector>

#include "data/seeding.h"

namespace auxft::datasets::synth {

using data::mix_seed;  // data/seeding.h

enum class Shape : int { kBottle, kMug, kBall, kBook, kClock, kPhone, kCone };

struct SynthClass {
  std::string key;                         // "bottle", used in file names
  Shape shape;
  std::vector<std::string> display_names;  // OpenImages DisplayNames written to the CSV
  bool distractor = false;                 // a class outside the remap table
};

// The classes in the fixed order that defines their index: 6 coarse classes
// whose display names are in the AuXFT remap table (bottle, mug, ball, book,
// clock, phone), then one distractor ("Traffic cone") that the importer
// must drop because the table does not list it.
const std::vector<SynthClass>& synth_classes();
constexpr int kNumCoarse = 6;
constexpr int kCanvasH = 192;  // canonical object height in pixels

enum class Pattern : int { kSolid, kStripes, kDiagonal, kChecker, kDots, kGradient, kRings, kBlotches };
constexpr int kNumPatterns = 8;

// Where the pattern (the second colour) lies on the body (world v2; v1 uses kWhole).
enum class Placement : int { kWhole, kTop, kBottom, kLeft, kRight, kBand };
constexpr int kNumPlacements = 6;

// A small mark on the body (world v2): a dot or a square at a fixed place.
struct Mark {
  double u = 0.5, v = 0.5;  // centre, as fractions of the body's extent
  double size = 0.06;       // side / diameter as a fraction of kCanvasH
  bool square = false;
};

struct Appearance {
  cv::Vec3b c1, c2, c3;  // main, pattern and detail colours (BGR)
  Pattern pattern = Pattern::kSolid;
  double period = 16;    // pattern period in canvas pixels
  double angle = 0;      // pattern orientation (radians)
  uint64_t texture_seed = 0;
  Placement placement = Placement::kWhole;
  std::vector<Mark> marks;  // drawn in mark_colour over the body
  cv::Vec3b mark_colour{255, 255, 255};
};

// Personal (POD) instances: kPersonalPerClass per coarse class, with ids
// kPersonalBase + 0.. (pre-training pools use ids < kPersonalBase).
constexpr int kPersonalPerClass = 3;
constexpr int kPersonalBase = 1000;

// A BGR colour from hue (degrees, any value; taken mod 360), saturation and value in [0, 1].
cv::Vec3b hsv_colour(double h, double s, double v);

// The appearance of instance `instance` of class `cls`; a pure function of
// its arguments. Instances with different ids get different colours and, for
// ids in the same group of kNumPatterns, different patterns.
Appearance instance_appearance(uint64_t seed, int cls, int instance);

struct ObjectImage {
  cv::Mat bgr;   // CV_8UC3, kCanvasH high
  cv::Mat mask;  // CV_8UC1, 255 inside the object
};

// Draws the class's shape with the instance's appearance. flat: no shading
// (used for depictions: a picture of the object on a poster).
ObjectImage render_object(const SynthClass& cls, const Appearance& app, bool flat = false);

}  // namespace auxft::datasets::synth
