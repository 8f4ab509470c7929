// What `auxft serve` runs behind its API: the detector, the prototype store
// and the Personalizer built on both (personalize/personalizer.h), one call
// at a time under one mutex (the detector's buffers are not shared between
// threads; inference runs one image at a time).
//
// The store file is changed only through personalize::update_store (flock on
// "<store>.lock", load, change, atomic rename), so the server, a second
// server and `auxft personalize enroll` on the same file lose nothing. After
// each change the in-memory copy becomes what was written and the
// Personalizer that detect uses is rebuilt on it.
#pragma once

#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "export/detector.h"
#include "nn/yolo/postprocess.h"
#include "personalize/ddfp.h"
#include "personalize/features.h"
#include "personalize/personalizer.h"
#include "personalize/store.h"

namespace auxft::serve {

struct EngineOptions {
  std::string model;     // any file exporting::load_detector reads
  std::string store = "auxft-store.json";  // prototype store (created on the first enrolment)
  std::string features;  // auxft | last | concat; "" = the store's, else auxft when the model has a Translator, else last
  int imgsz = 0;         // 0 = the model's
};

struct DetectTiming {
  double preprocess = 0, inference = 0, nms = 0, personalize = 0;
};

struct EnrollTiming {
  double features = 0, store = 0;  // letterbox + forward + pooling; the store's locked read-modify-write
};

class Engine {
 public:
  // Loads the model and (when it exists) the store. Throws naming the file:
  // an unreadable model or store, a store made with another model or features.
  explicit Engine(const EngineOptions& opt);

  // Personal detections on a decoded BGR image, boxes in its pixels.
  std::vector<personalize::PersonalDetection> detect(const cv::Mat& bgr, const nn::NmsOptions& nms,
                                                     bool consider_coarse, DetectTiming& timing);
  // Adds the box (image pixels) as `name` to the store. Coarse class: `coarse`
  // when given; else an existing instance's; else the detector's class for
  // the box (ApiError 400 when nothing overlaps it). ApiError 409 when the
  // name exists under another coarse class.
  personalize::StoreInstance enroll(const cv::Mat& bgr, const personalize::PixelBox& box, const std::string& name,
                                    std::optional<int> coarse, EnrollTiming& timing);
  std::vector<personalize::StoreInstance> instances() const;
  size_t instance_count() const;
  void remove(const std::string& name);                          // ApiError 404 when missing
  void rename(const std::string& from, const std::string& to);  // ApiError 404 / 409

  // Fixed after construction: safe to read without the lock.
  const exporting::Detector& model() const { return *model_; }
  const std::string& store_path() const { return opt_.store; }
  int imgsz() const { return imgsz_; }
  const std::string& features() const { return features_name_; }
  int64_t feature_dim() const { return feature_dim_; }

 private:
  personalize::FeatureOptions feature_options() const;
  // The store as update_store wrote it becomes the one detect uses.
  void adopt(personalize::PrototypeStore written);
  personalize::PrototypeStore update(const std::function<void(personalize::PrototypeStore&)>& change);

  EngineOptions opt_;
  mutable std::mutex mutex_;
  std::unique_ptr<exporting::Detector> model_;
  // The model file's sha256, hashed once here: every Personalizer (per enrol
  // and per store change) checks the store against it.
  std::string model_sha256_;
  personalize::FeatureKind kind_ = personalize::FeatureKind::auxft;
  personalize::PoolMode pool_ = personalize::PoolMode::mean;
  std::string features_name_;
  int64_t feature_dim_ = 0;
  int imgsz_ = 0;
  personalize::PrototypeStore store_;
  std::unique_ptr<personalize::Personalizer> personalizer_;
};

}  // namespace auxft::serve
