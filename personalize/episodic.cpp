// Episodic few-shot evaluation (see episodic.h).
#include "personalize/episodic.h"

#include <chrono>
#include <cmath>

#include "data/image.h"
#include "personalize/gt_box_accuracy.h"
#include "personalize/image_input.h"

namespace auxft::personalize {
namespace {

using Clock = std::chrono::steady_clock;
double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

train::BoxXyxy to_xyxy(const PixelBox& b) { return {b.x0, b.y0, b.x1, b.y1}; }

}  // namespace

nn::NmsOptions query_nms_options() {
  nn::NmsOptions o;
  o.conf = 0.001f;
  o.iou = 0.6f;
  o.max_det = 300;
  o.multi_label = false;
  return o;
}

MeanStd mean_std(const std::vector<double>& v) {
  MeanStd r;
  if (v.empty()) return r;
  for (double x : v) r.mean += x;
  r.mean /= static_cast<double>(v.size());
  double ss = 0;
  for (double x : v) ss += (x - r.mean) * (x - r.mean);
  r.std = std::sqrt(ss / static_cast<double>(v.size()));
  return r;
}

PixelBox square_box(const PixelBox& b, double expand_rate) {
  const double cx = (b.x0 + b.x1) / 2.0, cy = (b.y0 + b.y1) / 2.0;
  const double half = expand_rate * ((b.x1 - b.x0) + (b.y1 - b.y0)) / 4.0;
  return {static_cast<float>(cx - half), static_cast<float>(cy - half), static_cast<float>(cx + half),
          static_cast<float>(cy + half)};
}

FeatureCache::FeatureCache(FeatureExtractor& fx, int imgsz, nn::NmsOptions query_nms, GtBoxOptions gt)
    : fx_(fx), imgsz_(imgsz), nms_(query_nms), gt_(gt) {}

const ImageFeatures& FeatureCache::get(const data::Sample& s, bool as_support) {
  auto it = cache_.find(s.image);
  if (it != cache_.end() && (!as_support || has_support_[s.image])) return it->second;
  const auto t0 = Clock::now();
  const exporting::NetworkInput img = exporting::prepare_input(data::read_image(s.image), eval_input(imgsz_));
  ImageFeatures& f = cache_[s.image];
  f = ImageFeatures{};
  f.lb = img.geometry.lb;
  f.dets = fx_.run(img, nms_).on_input;
  const double ms_pass = ms_since(t0);
  // Support: vectors on the GT boxes (the detector still runs, as the reference's support pass).
  const auto t1 = Clock::now();
  for (const data::Box& b : s.boxes) {
    f.gt_fine.push_back(b.cls);
    const PixelBox c = label_to_canvas(b, img.geometry.lb);
    f.gt_canvas.push_back(gt_.square ? square_box(c, gt_.expand_rate) : c);
    if (as_support) {
      PixelBox box = f.gt_canvas.back();
      f.gt_vectors.push_back(fx_.vector(box));
    }
  }
  f.ms_support = ms_pass + ms_since(t1);
  // Query: one vector per detection (oracle-multi rounds the box in place).
  const auto t2 = Clock::now();
  for (nn::Detection& d : f.dets) {
    PixelBox box{d.x1, d.y1, d.x2, d.y2};
    f.det_vectors.push_back(fx_.vector(box));
    d.x1 = box.x0, d.y1 = box.y0, d.x2 = box.x1, d.y2 = box.y1;
  }
  f.ms_query = ms_pass + ms_since(t2);
  has_support_[s.image] = as_support;
  ++computed_;
  return f;
}

void EpisodeMetrics::add_image(const std::vector<train::Prediction>& preds, const std::vector<train::Label>& labels) {
  ++images_;
  bool hit = false;
  for (const auto& p : preds)
    for (const auto& l : labels) hit = hit || p.cls == l.cls;
  hits_ += hit ? 1 : 0;
  const auto tp = train::match_predictions(preds, labels);
  for (size_t i = 0; i < preds.size(); ++i) {
    tp_.push_back(tp[i]);
    conf_.push_back(preds[i].conf);
    pred_cls_.push_back(preds[i].cls);
  }
  for (const auto& l : labels) target_cls_.push_back(l.cls);
}

ApPair EpisodeMetrics::compute() const {
  bool any = false;
  for (const auto& row : tp_)
    for (bool b : row) any = any || b;
  if (!any) return {};  // the reference's get_ap(): (0, 0, 0) when nothing is correct
  const train::ApResult r = train::ap_per_class(tp_, conf_, pred_cls_, target_cls_);
  return {100.0 * r.map50_95, 100.0 * r.map50};
}

EpisodicSummary run_episodes(const EvalSet& set, FeatureCache& cache, const EpisodicOptions& opt) {
  const auto support = set.support_set();
  const auto query = set.query_set();
  const std::vector<int> idmap = set.meta().idmap_vector();
  auto coarse_of = [&](int fine) {
    if (fine < 0 || fine >= static_cast<int>(idmap.size()))
      throw std::runtime_error("fine class " + std::to_string(fine) + " has no idmap entry in " + set.meta().file);
    return idmap[fine];
  };
  auto learner = make_learner(opt.learner, opt.consider_coarse);
  EpisodicSummary sum;
  for (int64_t e = opt.first_episode; e < opt.first_episode + opt.episodes; ++e) {
    const Episode ep = set.episode(e);
    EpisodeResult r;
    learner->reset();
    // Support pass: GT boxes, fine labels per box (the reference indexes the
    // labels by image, §8.9: fixed), GT coarse ids.
    double ms = 0;
    for (int64_t i : ep.support) {
      const ImageFeatures& f = cache.get((*support)[static_cast<size_t>(i)], true);
      const auto t0 = Clock::now();
      for (size_t b = 0; b < f.gt_vectors.size(); ++b) learner->add(f.gt_vectors[b], coarse_of(f.gt_fine[b]), f.gt_fine[b]);
      ms += f.ms_support + ms_since(t0);
    }
    r.support_images = static_cast<int64_t>(ep.support.size());
    r.ms_enroll = r.support_images ? ms / static_cast<double>(r.support_images) : 0.0;
    r.prototypes = static_cast<int64_t>(learner->prototypes().size());
    // Query pass.
    EpisodeMetrics metrics;
    GtBoxTally gt_tally;
    ms = 0;
    for (int64_t i : ep.query) {
      // --query-gt-boxes: the GT vectors too (the detections and their vectors are the same).
      const ImageFeatures& f = cache.get((*query)[static_cast<size_t>(i)], opt.query_gt_boxes);
      if (opt.query_gt_boxes) {
        std::vector<int> coarse;
        for (int fine : f.gt_fine) coarse.push_back(coarse_of(fine));
        tally_gt_boxes(*learner, f.gt_vectors, coarse, f.gt_fine, gt_tally);
      }
      const auto t0 = Clock::now();
      std::vector<train::Prediction> preds;
      for (size_t k = 0; k < f.dets.size(); ++k) {
        const nn::Detection& d = f.dets[k];
        const int fine = learner->classify(f.det_vectors[k], d.cls);
        ++r.detections;
        if (fine == kNoFine) continue;
        ++r.kept;  // unknown coarse class or fallback won: dropped by clean_predictions
        preds.push_back({to_xyxy(canvas_to_original({d.x1, d.y1, d.x2, d.y2}, f.lb)), d.conf, fine});
      }
      std::vector<train::Label> labels;
      for (size_t g = 0; g < f.gt_fine.size(); ++g)
        labels.push_back({to_xyxy(canvas_to_original(f.gt_canvas[g], f.lb)), f.gt_fine[g]});
      metrics.add_image(preds, labels);
      ms += f.ms_query + ms_since(t0);
    }
    r.query_images = static_cast<int64_t>(ep.query.size());
    r.ms_query = r.query_images ? ms / static_cast<double>(r.query_images) : 0.0;
    const ApPair ap = metrics.compute();
    r.map50_95 = ap.map50_95;
    r.map50 = ap.map50;
    r.accuracy = metrics.accuracy();
    r.gt_top1 = gt_tally.percent();
    r.gt_boxes = gt_tally.boxes;
    sum.episodes.push_back(r);
    if (opt.log && ((e - opt.first_episode + 1) % 10 == 0 || e + 1 == opt.first_episode + opt.episodes))
      std::fprintf(opt.log, "  episode %lld/%lld: mAP50-95 %.1f, acc %.1f, %lld/%lld detections labelled (%lld images computed)\n",
                   static_cast<long long>(e - opt.first_episode + 1), static_cast<long long>(opt.episodes), r.map50_95,
                   r.accuracy, static_cast<long long>(r.kept), static_cast<long long>(r.detections),
                   static_cast<long long>(cache.computed()));
  }
  std::vector<double> a, b, c, d, g, t;
  for (const auto& r : sum.episodes) {
    t.push_back(r.gt_top1);
    a.push_back(r.map50_95);
    b.push_back(r.map50);
    c.push_back(r.accuracy);
    d.push_back(r.ms_enroll);
    g.push_back(r.ms_query);
  }
  sum.map50_95 = mean_std(a);
  sum.map50 = mean_std(b);
  sum.accuracy = mean_std(c);
  sum.ms_enroll = mean_std(d);
  sum.ms_query = mean_std(g);
  sum.query_gt_boxes = opt.query_gt_boxes;
  if (opt.query_gt_boxes) sum.gt_top1 = mean_std(t);
  return sum;
}

}  // namespace auxft::personalize
