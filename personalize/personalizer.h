// Personalization at deployment (`auxft personalize enroll|detect`):
// enrolling an instance pools its box with DDFP and adds the vector to the
// prototype store (no retraining); detecting runs the detector, pools every
// detection and lets the conditional learner, loaded from the store, turn
// the coarse class into a personal instance when one of that coarse class
// is enrolled. Both take the image as the network input of input_options()
// (the auxft_eval letterbox, export/predict_input.h; the caller decodes and
// prepares it) and run the predict pipeline (export/predict.h).
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "export/detector.h"
#include "export/predict_input.h"
#include "nn/yolo/postprocess.h"
#include "personalize/features.h"
#include "personalize/store.h"

namespace auxft::personalize {

// The detection that best overlaps `box` (IoU >= min_iou, ties to the first
// = highest score), or -1.
int best_matching_detection(const std::vector<nn::Detection>& dets, const PixelBox& box, float min_iou = 0.5f);

struct PersonalDetection {
  nn::Detection det;   // in original image pixels; cls = the detector's coarse class
  int fine = kNoFine;  // the store's instance, or kNoFine
  std::string label;   // the instance name, else the coarse class name
  // The match score: cosine similarity (1 - cos distance, in [-1, 1]) of the
  // detection's vector to the matched instance's prototype; for a coarse
  // detection, to the nearest instance of its coarse class (0 when none).
  float score = 0;
  // A coarse detection of a class that has enrolled instances: the coarse
  // fallback won (--coarse). False for classes nothing was enrolled under.
  bool fallback = false;
  bool personal() const { return fine != kNoFine; }
};

class Personalizer {
 public:
  // imgsz 0 = the model's. The store must have been made with the same model
  // file (checked by hash) and the same features, else std::runtime_error.
  Personalizer(exporting::Detector& model, const FeatureOptions& features, PrototypeStore& store, int imgsz = 0,
               oracle::Oracle* oracle = nullptr);
  // The same with the model file's sha256 (util::sha256_file(model.path()))
  // known already: a server hashes its model once, not per request.
  Personalizer(exporting::Detector& model, const std::string& model_sha256, const FeatureOptions& features,
               PrototypeStore& store, int imgsz = 0, oracle::Oracle* oracle = nullptr);

  // How to prepare an image for enroll / detect: {auxft_eval, imgsz()}.
  exporting::InputOptions input_options() const;

  // Enrolls the box (x0, y0, x1, y1 in the image's pixels) as `name`. The
  // coarse class: `coarse` when given, else what the detector predicts for
  // that box (NMS conf 0.001, IoU 0.6; best IoU >= 0.5), else throws.
  // Throws std::invalid_argument when `in` is not an input of input_options().
  const StoreInstance& enroll(const exporting::NetworkInput& in, const PixelBox& box, const std::string& name,
                              std::optional<int> coarse = std::nullopt);
  // Detections (NMS at conf / iou) with their personal labels, boxes in the image's pixels.
  std::vector<PersonalDetection> detect(const exporting::NetworkInput& in, float conf = 0.25f, float iou = 0.7f,
                                        bool consider_coarse = false);
  // The same with every NMS option (e.g. nms.classes: keep only these coarse classes).
  std::vector<PersonalDetection> detect(const exporting::NetworkInput& in, const nn::NmsOptions& nms,
                                        bool consider_coarse);
  int imgsz() const { return imgsz_; }
  // The forward and NMS times of the last detect() (export/predict.h ms_inf, ms_post).
  struct Timing {
    double inference_ms = 0, nms_ms = 0;
  };
  const Timing& last_timing() const { return last_timing_; }

 private:
  // model_sha256 null: hash the model file here.
  Personalizer(exporting::Detector& model, const FeatureOptions& features, PrototypeStore& store, int imgsz,
               oracle::Oracle* oracle, const std::string* model_sha256);
  void check_input(const exporting::NetworkInput& in) const;
  exporting::Detector& model_;
  FeatureExtractor fx_;
  PrototypeStore& store_;
  int imgsz_;
  Timing last_timing_;
};

}  // namespace auxft::personalize
