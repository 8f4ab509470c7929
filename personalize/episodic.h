// Episodic few-shot evaluation (auxft.md §6): per episode, reset the learner,
// enroll the support images' GT boxes (fine label, GT coarse id = idmap(fine),
// conf 1), then classify every query detection (conf 0.001, IoU 0.6, at most
// 300, coarse class from the detector), drop the kNoFine ones, un-letterbox
// and clip (clean_predictions), and score the fine classes:
//   mAP50-95 = mean over (GT classes x 10 IoU thresholds) of ultralytics' AP x 100,
//              0 when no prediction is correct at any threshold (the reference's Metrics);
//   retrieval accuracy = 100 * (query images with any surviving prediction whose
//              fine class is one of the image's GT classes) / query images.
// Aggregated as mean and population std over the episodes.
//
// Speed-up that does not change any number: the detector, the Translator and
// DDFP are deterministic per image, so each image's detections and vectors
// are computed once (FeatureCache) and reused by every episode that lists it;
// the per-image times reported are those measured on that one pass plus the
// per-episode learner and scoring time.
#pragma once

#include <cstdint>
#include <cstdio>
#include <map>
#include <string>
#include <vector>

#include "personalize/eval_sets.h"
#include "nn/yolo/postprocess.h"
#include "data/transforms.h"
#include "personalize/features.h"
#include "personalize/fewshot.h"
#include "train/metrics.h"

namespace auxft::personalize {

// One image's cached pass: GT (fine ids; canvas and original pixels) and
// the query detections with their vectors.
struct ImageFeatures {
  data::Letterbox lb;
  std::vector<int> gt_fine;
  std::vector<PixelBox> gt_canvas;
  std::vector<std::vector<float>> gt_vectors;  // support vectors (on the GT boxes)
  std::vector<nn::Detection> dets;             // query detections (canvas px; oracle-multi: rounded)
  std::vector<std::vector<float>> det_vectors;
  double ms_support = 0, ms_query = 0;         // detector + features for each use
};

// --square_boxes [--expand_rate r]: every GT box (support and scored query)
// becomes a square of side r (w + h)/2 around its centre (auxft.md §6.3).
struct GtBoxOptions {
  bool square = false;
  double expand_rate = 1.0;
};
PixelBox square_box(const PixelBox& b, double expand_rate);

class FeatureCache {
 public:
  FeatureCache(FeatureExtractor& fx, int imgsz, nn::NmsOptions query_nms, GtBoxOptions gt = {});
  // The pass of sample s (computed on first use). as_support: also the GT vectors.
  const ImageFeatures& get(const data::Sample& s, bool as_support);
  int64_t computed() const { return computed_; }

 private:
  FeatureExtractor& fx_;
  int imgsz_;
  nn::NmsOptions nms_;
  GtBoxOptions gt_;
  std::map<std::string, ImageFeatures> cache_;
  std::map<std::string, bool> has_support_;
  int64_t computed_ = 0;
};

struct EpisodeResult {
  double map50_95 = 0, map50 = 0, accuracy = 0;
  double ms_enroll = 0, ms_query = 0;  // per support / query image
  int64_t support_images = 0, query_images = 0, prototypes = 0;
  int64_t detections = 0, kept = 0;  // query detections, and those given a fine label
  double gt_top1 = 0;                 // --query-gt-boxes: fine top-1 % on the GT query boxes
  int64_t gt_boxes = 0;               // the GT query boxes scored
};

struct MeanStd {
  double mean = 0, std = 0;
};
MeanStd mean_std(const std::vector<double>& v);  // population std (np.std)

struct EpisodicSummary {
  std::vector<EpisodeResult> episodes;
  MeanStd map50_95, map50, accuracy, ms_enroll, ms_query;
  bool query_gt_boxes = false;  // gt_top1 was computed
  MeanStd gt_top1;
};

struct EpisodicOptions {
  int64_t episodes = 100;
  int64_t first_episode = 0;
  std::string learner = "conditional";
  bool consider_coarse = false;   // --coarse: keep the fallback centroid per coarse set
  bool query_gt_boxes = false;    // also classify every GT query box (gt_box_accuracy.h)
  std::FILE* log = nullptr;       // progress lines (one per 10 episodes), or none
};

// The query-pass NMS of the reference: conf 0.001, IoU 0.6, max_det 300, class-aware.
nn::NmsOptions query_nms_options();

// Scores one episode's fine-class predictions (already cleaned, in original
// pixels) against the GT, as the reference's Metrics: returns
// {mAP50-95, mAP50} x 100, 0 when nothing is correct.
struct ApPair {
  double map50_95 = 0, map50 = 0;
};
class EpisodeMetrics {
 public:
  void add_image(const std::vector<train::Prediction>& preds, const std::vector<train::Label>& labels);
  ApPair compute() const;
  double accuracy() const { return images_ ? 100.0 * hits_ / images_ : 0.0; }

 private:
  std::vector<std::array<bool, train::kIouThresholds>> tp_;
  std::vector<double> conf_;
  std::vector<int64_t> pred_cls_, target_cls_;
  int64_t images_ = 0, hits_ = 0;
};

EpisodicSummary run_episodes(const EvalSet& set, FeatureCache& cache, const EpisodicOptions& opt);

}  // namespace auxft::personalize
