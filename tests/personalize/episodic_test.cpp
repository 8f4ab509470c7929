// The episodic evaluation end to end on the synthetic POD-layout set with a
// small untrained model (class biases zeroed so that it detects plenty):
// the episode structure (POD 5-shot = every support image, identical
// episodes, std 0), the per-image cache, the feature dimensions, the
// checkpoint loader, and the canvas <-> original box mapping.
#include <gtest/gtest.h>

#include <filesystem>

#include "personalize/eval_sets.h"
#include "export/export_model.h"
#include "datasets/synth.h"
#include "nn/translator.h"
#include "nn/yolo/yolov8.h"
#include "data/image.h"
#include "export/detector.h"
#include "export/detector_frozen.h"
#include "personalize/episodic.h"
#include "personalize/gt_box_accuracy.h"
#include "personalize/image_input.h"
#include "personalize/upper_limit.h"
#include "train/checkpoint.h"
#include "tests/support/temp_dirs.h"

namespace auxft::personalize {
namespace {

namespace fs = std::filesystem;
using exporting::load_detector;

struct Fixture {
  std::string pod, model;
};

// Built once per process: synthetic POD set + a checkpoint in the trainer's format.
const Fixture& fixture() {
  static const Fixture f = [] {
    Fixture r;
    const fs::path dir = fs::path(::testing::TempDir()) / ("pers_episodic_" + std::to_string(::getpid()));
    auxft::testing::remove_at_exit(dir);
    datasets::SynthOptions so;
    so.out = (dir / "synth").string();
    so.quiet = true;
    so.threads = 1;
    so.train_images = so.val_images = so.test_images = 0;
    r.pod = datasets::generate_synth(so).pod_dir;

    nn::YoloV8Options yo;
    yo.nc = 31;
    yo.seed = 3;
    nn::YoloV8 yolo(yo);
    nn::TranslatorConfig tc;
    const auto ch = yolo.feature_channels();
    tc.in_channels = {ch[0], ch[1], ch[2]};
    Generator gen(5);
    nn::Translator tr(tc, &gen);
    nn::NamedTensors all = yolo.state_dict();
    for (auto& [k, t] : all)  // scores near 0.5 everywhere: many detections
      if (k.find("model.22.cv3.") == 0 && k.find(".2.bias") != std::string::npos) t.fill_(0.0);
    for (auto& kv : tr.state_dict()) all.push_back(kv);
    train::Metadata meta{{"arch", "yolov8n"}, {"nc", "31"}, {"imgsz", "64"}, {"translator", "3x3"},
                         {"resample", "reference"}, {"names", "a\nb"}};
    r.model = (dir / "model.safetensors").string();
    train::save_model_checkpoint(r.model, all, meta);
    return r;
  }();
  return f;
}

// The fixture's POD-layout set with `support` images per instance.
EvalSet open_pod(int support) {
  EvalSetOptions so;
  so.kind = EvalSetKind::kPOD;
  so.root = fixture().pod;
  so.support = support;
  so.scan.quiet = true;
  return EvalSet::open(so);
}

TEST(Episodic, LoadsTheTrainerCheckpoint) {
  const auto m = load_detector(fixture().model);
  EXPECT_EQ(m->nc(), 31);
  ASSERT_TRUE(m->has_translator());
  EXPECT_EQ(m->imgsz(), 64);
  EXPECT_EQ(m->names().size(), 31u);
  EXPECT_EQ(m->names()[1], "b");
  EXPECT_EQ(m->names()[2], "class2");
  EXPECT_GT(m->num_parameters(true), m->num_parameters(false));
}

TEST(Episodic, FiveShotPodEpisodesAreIdentical) {
  const auto m = load_detector(fixture().model);
  const EvalSet set = open_pod(5);
  FeatureExtractor fx(*m, {});
  EXPECT_EQ(fx.dim(), 384);
  FeatureCache cache(fx, 64, query_nms_options());
  EpisodicOptions eo;
  eo.episodes = 3;
  const EpisodicSummary s = run_episodes(set, cache, eo);
  ASSERT_EQ(s.episodes.size(), 3u);
  const EpisodeResult& e0 = s.episodes[0];
  EXPECT_EQ(e0.support_images, static_cast<int64_t>(set.support_set()->size()));  // all 5 of every instance
  EXPECT_EQ(e0.query_images, static_cast<int64_t>(set.query_set()->size()));
  EXPECT_EQ(e0.prototypes, static_cast<int64_t>(set.meta().fine_names.size()));
  EXPECT_GT(e0.detections, 0);
  EXPECT_LE(e0.detections, 300 * e0.query_images);
  EXPECT_DOUBLE_EQ(s.map50_95.std, 0.0);
  EXPECT_DOUBLE_EQ(s.accuracy.std, 0.0);
  EXPECT_GE(s.map50_95.mean, 0.0);
  EXPECT_LE(s.map50_95.mean, 100.0);
  // Each image went through the network once for the three episodes.
  EXPECT_EQ(cache.computed(), e0.support_images + e0.query_images);
}

TEST(Episodic, OneShotUsesOneImagePerInstanceAndOtherFeatureKinds) {
  const auto m = load_detector(fixture().model);
  const EvalSet set = open_pod(1);
  for (const auto& [kind, dim] : {std::pair{FeatureKind::last, 256}, std::pair{FeatureKind::concat, 448}}) {
    FeatureOptions fo;
    fo.kind = kind;
    FeatureExtractor fx(*m, fo);
    EXPECT_EQ(fx.dim(), dim);
    FeatureCache cache(fx, 64, query_nms_options());
    EpisodicOptions eo;
    eo.episodes = kind == FeatureKind::last ? 100 : 2;  // the CI-size run: 100 episodes
    eo.learner = "protonet-l2";
    const EpisodicSummary s = run_episodes(set, cache, eo);
    ASSERT_EQ(static_cast<int64_t>(s.episodes.size()), eo.episodes);
    // Every image ran through the network once, whatever the episode count.
    EXPECT_LE(cache.computed(), static_cast<int64_t>(set.support_set()->size() + set.query_set()->size()));
    EXPECT_EQ(s.episodes[0].support_images, static_cast<int64_t>(set.meta().fine_names.size()));
    EXPECT_EQ(s.episodes[0].prototypes, static_cast<int64_t>(set.meta().fine_names.size()));
    // Flat protonet: every detection gets a fine label.
    EXPECT_EQ(s.episodes[0].kept, s.episodes[0].detections);
  }
  FeatureOptions fo;
  fo.kind = FeatureKind::oracle_single;
  EXPECT_THROW(FeatureExtractor(*m, fo), std::invalid_argument);  // needs an oracle
}

TEST(Episodic, ExportedModelGivesTheSameVectors) {
  const std::string out = fs::path(fixture().model).replace_extension(".auxft.safetensors").string();
  exporting::export_safetensors(fixture().model, out);
  const auto ck = load_detector(fixture().model), fz = load_detector(out);
  ASSERT_NE(dynamic_cast<exporting::FrozenDetector*>(fz.get()), nullptr);
  EXPECT_EQ(fz->nc(), 31);
  EXPECT_EQ(fz->imgsz(), 64);
  EXPECT_EQ(fz->feature_channels(), ck->feature_channels());
  EXPECT_EQ(fz->r1_channels(), 384);
  EXPECT_EQ(fz->num_parameters(true), ck->num_parameters(true) - ck->num_parameters(false) + fz->num_parameters(false));
  const exporting::NetworkInput img = exporting::prepare_input(
      data::read_image((fs::path(fixture().pod) / "train" / "images" / "mug1_0.jpg").string()), eval_input(64));
  for (FeatureKind kind : {FeatureKind::auxft, FeatureKind::concat}) {
    FeatureOptions fo;
    fo.kind = kind;
    FeatureExtractor a(*ck, fo), b(*fz, fo);
    a.run(img, query_nms_options());
    b.run(img, query_nms_options());
    PixelBox box{10, 12, 40, 50}, box2 = box;
    const auto va = a.vector(box), vb = b.vector(box2);
    ASSERT_EQ(va.size(), vb.size());
    double m = 0;
    for (size_t i = 0; i < va.size(); ++i) m = std::max(m, static_cast<double>(std::fabs(va[i] - vb[i])));
    EXPECT_LE(m, 1e-4) << to_string(kind);
  }
}

TEST(Episodic, MaskExtraAndSquareBoxes) {
  const auto m = load_detector(fixture().model);
  FeatureOptions fo;
  fo.kind = FeatureKind::last;
  fo.keep_classes = {3, 10};
  FeatureExtractor fx(*m, fo);
  const exporting::NetworkInput img = exporting::prepare_input(
      data::read_image((fs::path(fixture().pod) / "train" / "images" / "mug1_0.jpg").string()), eval_input(64));
  const auto dets = fx.run(img, query_nms_options()).on_input;
  ASSERT_FALSE(dets.empty());
  for (const auto& d : dets) EXPECT_TRUE(d.cls == 3 || d.cls == 10) << d.cls;
  // Square of side r (w + h)/2 around the centre: 20x10 at (10, 20) -> 15x15, x2 -> 30x30.
  const PixelBox sq = square_box({0, 15, 20, 25}, 1.0), sq2 = square_box({0, 15, 20, 25}, 2.0);
  EXPECT_FLOAT_EQ(sq.x0, 2.5f);
  EXPECT_FLOAT_EQ(sq.x1, 17.5f);
  EXPECT_FLOAT_EQ(sq.y0, 12.5f);
  EXPECT_FLOAT_EQ(sq.y1, 27.5f);
  EXPECT_FLOAT_EQ(sq2.x1 - sq2.x0, 30.0f);
}

// --query-gt-boxes: queries equal to the 1-shot support, classified against
// prototypes from the same GT boxes, are all correct (deterministic features).
TEST(Episodic, QueryGtBoxesOnTheSupportImagesAreAllCorrect) {
  const auto m = load_detector(fixture().model);
  const EvalSet set = open_pod(1);
  FeatureOptions fo;
  fo.kind = FeatureKind::last;
  FeatureExtractor fx(*m, fo);
  FeatureCache cache(fx, 64, query_nms_options());
  const std::vector<int> idmap = set.meta().idmap_vector();
  const Episode ep = set.episode(0);
  const auto support = set.support_set();
  // (Conditional only: on this untrained model the flat protonets' cos and l2
  // distances are far below the 1e-5 offset, 1/(d + 1e-5) ties, the first prototype wins.)
  for (const char* name : {"conditional"}) {
    SCOPED_TRACE(name);
    auto learner = make_learner(name, false);
    int64_t boxes = 0;
    for (int64_t i : ep.support) {
      const ImageFeatures& f = cache.get((*support)[static_cast<size_t>(i)], true);
      for (size_t b = 0; b < f.gt_vectors.size(); ++b) learner->add(f.gt_vectors[b], idmap[f.gt_fine[b]], f.gt_fine[b]);
      boxes += static_cast<int64_t>(f.gt_fine.size());
    }
    GtBoxTally t;
    for (int64_t i : ep.support) {
      // Again from the image file (not the cached pass): the same vectors.
      FeatureCache fresh(fx, 64, query_nms_options());
      const ImageFeatures& f = fresh.get((*support)[static_cast<size_t>(i)], true);
      std::vector<int> coarse;
      for (int fine : f.gt_fine) coarse.push_back(idmap[fine]);
      tally_gt_boxes(*learner, f.gt_vectors, coarse, f.gt_fine, t);
    }
    ASSERT_GT(boxes, 0);
    EXPECT_EQ(t.boxes, boxes);
    EXPECT_EQ(t.correct, boxes);
    EXPECT_DOUBLE_EQ(t.percent(), 100.0);
  }
  // In run_episodes: the flag adds gt_top1 over every GT query box and changes nothing else.
  EpisodicOptions eo;
  eo.episodes = 2;
  const EpisodicSummary plain = run_episodes(set, cache, eo);
  eo.query_gt_boxes = true;
  const EpisodicSummary gt = run_episodes(set, cache, eo);
  EXPECT_FALSE(plain.query_gt_boxes);
  ASSERT_TRUE(gt.query_gt_boxes);
  int64_t query_boxes = 0;
  for (int64_t i : set.episode(0).query) query_boxes += static_cast<int64_t>((*set.query_set())[static_cast<size_t>(i)].boxes.size());
  EXPECT_EQ(gt.episodes[0].gt_boxes, query_boxes);
  EXPECT_GE(gt.gt_top1.mean, 0.0);
  EXPECT_LE(gt.gt_top1.mean, 100.0);
  EXPECT_DOUBLE_EQ(gt.map50_95.mean, plain.map50_95.mean);
  EXPECT_DOUBLE_EQ(gt.accuracy.mean, plain.accuracy.mean);
  EXPECT_EQ(gt.episodes[0].detections, plain.episodes[0].detections);
}

// The upper limit over the whole query folder: one pass per query image, the
// same numbers from any plain feature kind's cache (only the detections count),
// and equal to scoring the cached images one by one.
TEST(Episodic, UpperLimitScoresEveryQueryImageOnce) {
  const auto m = load_detector(fixture().model);
  const EvalSet set = open_pod(1);
  FeatureOptions fo;
  fo.kind = FeatureKind::last;
  FeatureExtractor fx(*m, fo);
  FeatureCache cache(fx, 64, query_nms_options());
  const EpisodicSummary s = upper_limit(set, cache);
  ASSERT_EQ(s.episodes.size(), 1u);
  const auto& query = set.query_set()->samples();
  EXPECT_EQ(s.episodes[0].query_images, static_cast<int64_t>(query.size()));
  EXPECT_EQ(cache.computed(), static_cast<int64_t>(query.size()));
  EpisodeMetrics by_hand;
  int64_t dets = 0;
  for (const auto& q : query) {
    add_upper_limit_image(cache.get(q, false), set.meta().idmap_vector(), set.meta().file, by_hand);
    dets += static_cast<int64_t>(cache.get(q, false).dets.size());
  }
  EXPECT_GT(dets, 0);
  EXPECT_EQ(s.episodes[0].detections, dets);
  EXPECT_DOUBLE_EQ(s.map50_95.mean, by_hand.compute().map50_95);
  EXPECT_DOUBLE_EQ(s.accuracy.mean, by_hand.accuracy());
  EXPECT_DOUBLE_EQ(s.map50_95.std, 0.0);
  fo.kind = FeatureKind::concat;
  FeatureExtractor fx2(*m, fo);
  FeatureCache cache2(fx2, 64, query_nms_options());
  const EpisodicSummary s2 = upper_limit(set, cache2);
  EXPECT_DOUBLE_EQ(s2.map50_95.mean, s.map50_95.mean);
  EXPECT_DOUBLE_EQ(s2.map50.mean, s.map50.mean);
  EXPECT_DOUBLE_EQ(s2.accuracy.mean, s.accuracy.mean);
}

TEST(Episodic, CanvasOriginalRoundTrip) {
  // A 100 x 50 (w x h) image on a 64 canvas: resized 64 x 32, top pad 16.
  cv::Mat img(50, 100, CV_8UC3, cv::Scalar(10, 20, 30));
  const exporting::NetworkInput in = exporting::prepare_input(img, eval_input(64));
  const data::Letterbox& lb = in.geometry.lb;
  EXPECT_EQ(lb.resized_w, 64);
  EXPECT_EQ(lb.resized_h, 32);
  EXPECT_EQ(lb.top, 16);
  const data::Box b{0, 0.5f, 0.5f, 0.4f, 0.2f};  // original pixels (30, 20)-(70, 30)
  const PixelBox c = label_to_canvas(b, lb);
  EXPECT_NEAR(c.x0, 19.2, 1e-4);
  EXPECT_NEAR(c.y0, 16 + 12.8, 1e-4);
  const PixelBox o = canvas_to_original(c, lb);
  EXPECT_NEAR(o.x0, 30, 1e-4);
  EXPECT_NEAR(o.y0, 20, 1e-4);
  EXPECT_NEAR(o.x1, 70, 1e-4);
  EXPECT_NEAR(o.y1, 30, 1e-4);
  const PixelBox back = original_to_canvas(o, lb);
  EXPECT_NEAR(back.x1, c.x1, 1e-4);
  // Clipping to the image.
  const PixelBox clipped = canvas_to_original({-5, 0, 70, 64}, lb);
  EXPECT_FLOAT_EQ(clipped.x0, 0);
  EXPECT_FLOAT_EQ(clipped.y0, 0);
  EXPECT_FLOAT_EQ(clipped.x1, 100);
  EXPECT_FLOAT_EQ(clipped.y1, 50);
}

}  // namespace
}  // namespace auxft::personalize
