// The non-episodic coarse upper limit (see upper_limit.h).
#include "personalize/upper_limit.h"

#include <stdexcept>
#include <string>

#include "personalize/image_input.h"

namespace auxft::personalize {
namespace {

train::BoxXyxy original_xyxy(const PixelBox& canvas, const data::Letterbox& lb) {
  const PixelBox o = canvas_to_original(canvas, lb);
  return {o.x0, o.y0, o.x1, o.y1};
}

}  // namespace

void add_upper_limit_image(const ImageFeatures& f, const std::vector<int>& idmap, const std::string& meta_file,
                           EpisodeMetrics& m) {
  std::vector<train::Prediction> preds;
  for (const nn::Detection& d : f.dets) preds.push_back({original_xyxy({d.x1, d.y1, d.x2, d.y2}, f.lb), d.conf, d.cls});
  std::vector<train::Label> labels;
  for (size_t g = 0; g < f.gt_fine.size(); ++g) {
    const int fine = f.gt_fine[g];
    if (fine < 0 || fine >= static_cast<int>(idmap.size()))
      throw std::runtime_error("upper limit: fine class " + std::to_string(fine) + " has no idmap entry in " +
                               meta_file);
    labels.push_back({original_xyxy(f.gt_canvas[g], f.lb), idmap[static_cast<size_t>(fine)]});
  }
  m.add_image(preds, labels);
}

EpisodicSummary upper_limit(const EvalSet& set, FeatureCache& cache) {
  const auto query = set.query_set();
  const std::vector<int> idmap = set.meta().idmap_vector();
  EpisodeMetrics metrics;
  EpisodeResult r;
  double ms = 0;
  for (const data::Sample& s : query->samples()) {
    const ImageFeatures& f = cache.get(s, false);
    add_upper_limit_image(f, idmap, set.meta().file, metrics);
    r.detections += static_cast<int64_t>(f.dets.size());
    ms += f.ms_query;
  }
  r.kept = r.detections;
  r.query_images = static_cast<int64_t>(query->size());
  r.ms_query = r.query_images ? ms / static_cast<double>(r.query_images) : 0.0;
  const ApPair ap = metrics.compute();
  r.map50_95 = ap.map50_95;
  r.map50 = ap.map50;
  r.accuracy = metrics.accuracy();
  EpisodicSummary sum;
  sum.episodes.push_back(r);
  sum.map50_95 = {r.map50_95, 0};
  sum.map50 = {r.map50, 0};
  sum.accuracy = {r.accuracy, 0};
  sum.ms_query = {r.ms_query, 0};
  return sum;
}

}  // namespace auxft::personalize
