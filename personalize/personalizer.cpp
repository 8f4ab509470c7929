// Enrolment and personal detection (see personalizer.h).
#include "personalize/personalizer.h"

#include <algorithm>
#include <stdexcept>

#include "util/sha256.h"
#include "personalize/episodic.h"
#include "personalize/image_input.h"

namespace auxft::personalize {
namespace {

float iou(const nn::Detection& d, const PixelBox& b) {
  const float iw = std::max(0.0f, std::min(d.x2, b.x1) - std::max(d.x1, b.x0));
  const float ih = std::max(0.0f, std::min(d.y2, b.y1) - std::max(d.y1, b.y0));
  const float inter = iw * ih;
  const float u = (d.x2 - d.x1) * (d.y2 - d.y1) + (b.x1 - b.x0) * (b.y1 - b.y0) - inter;
  return u > 0 ? inter / u : 0.0f;
}

}  // namespace

int best_matching_detection(const std::vector<nn::Detection>& dets, const PixelBox& box, float min_iou) {
  int best = -1;
  float best_iou = min_iou;
  for (size_t i = 0; i < dets.size(); ++i) {
    const float v = iou(dets[i], box);
    if (v > best_iou || (best < 0 && v >= min_iou)) {
      best = static_cast<int>(i);
      best_iou = v;
    }
  }
  return best;
}

Personalizer::Personalizer(exporting::Detector& model, const FeatureOptions& features, PrototypeStore& store,
                           int imgsz, oracle::Oracle* oracle)
    : Personalizer(model, features, store, imgsz, oracle, nullptr) {}

Personalizer::Personalizer(exporting::Detector& model, const std::string& model_sha256, const FeatureOptions& features,
                           PrototypeStore& store, int imgsz, oracle::Oracle* oracle)
    : Personalizer(model, features, store, imgsz, oracle, &model_sha256) {}

Personalizer::Personalizer(exporting::Detector& model, const FeatureOptions& features, PrototypeStore& store,
                           int imgsz, oracle::Oracle* oracle, const std::string* model_sha256)
    : model_(model), fx_(model, features, oracle), store_(store),
      imgsz_(imgsz > 0 ? imgsz : static_cast<int>(model.imgsz())) {
  const std::string hash = model_sha256 ? *model_sha256 : util::sha256_file(model.path());
  if (store_.instances.empty()) {
    store_.model_sha256 = hash;
    store_.features = to_string(features.kind);
    store_.pool = to_string(fx_.options().pool);
    store_.dim = fx_.dim();
    return;
  }
  if (store_.model_sha256 != hash)
    throw std::runtime_error("the prototype store was made with another model (sha256 " + store_.model_sha256 +
                             "), not " + model.path() + " (" + hash + "): its vectors do not apply");
  if (store_.features != to_string(features.kind) || store_.dim != fx_.dim())
    throw std::runtime_error("the prototype store holds " + store_.features + " features of dim " +
                             std::to_string(store_.dim) + ", not " + to_string(features.kind) + " (dim " +
                             std::to_string(fx_.dim()) + ")");
}

exporting::InputOptions Personalizer::input_options() const { return eval_input(imgsz_); }

void Personalizer::check_input(const exporting::NetworkInput& in) const {
  const exporting::InputGeometry& g = in.geometry;
  if (g.style != exporting::InputStyle::auxft_eval || g.input_h != imgsz_ || g.input_w != imgsz_)
    throw std::invalid_argument("personalize: the image must be prepared with input_options() (the AuXFT " +
                                std::to_string(imgsz_) + "x" + std::to_string(imgsz_) + " letterbox), got a " +
                                std::to_string(g.input_w) + "x" + std::to_string(g.input_h) + " input");
}

const StoreInstance& Personalizer::enroll(const exporting::NetworkInput& in, const PixelBox& box,
                                          const std::string& name, std::optional<int> coarse) {
  check_input(in);
  const int64_t W = in.geometry.image_w, H = in.geometry.image_h;
  if (!(box.x1 > box.x0 && box.y1 > box.y0) || box.x1 < 0 || box.y1 < 0 || box.x0 > W || box.y0 > H)
    throw std::invalid_argument("enroll: box (" + std::to_string(box.x0) + ", " + std::to_string(box.y0) + ", " +
                                std::to_string(box.x1) + ", " + std::to_string(box.y1) + ") is empty or outside the " +
                                std::to_string(W) + "x" + std::to_string(H) + " image");
  const std::vector<nn::Detection> dets = fx_.run(in, query_nms_options()).on_input;
  PixelBox canvas = original_to_canvas(box, in.geometry.lb);
  int c = coarse.value_or(-1);
  if (!coarse) {
    const int k = best_matching_detection(dets, canvas);
    if (k < 0)
      throw std::runtime_error("enroll '" + name +
                               "': the detector finds nothing overlapping the box (IoU >= 0.5); pass --coarse");
    c = dets[static_cast<size_t>(k)].cls;
  }
  if (c < 0 || c >= model_.nc())
    throw std::invalid_argument("enroll: coarse class " + std::to_string(c) + " outside 0.." +
                                std::to_string(model_.nc() - 1));
  return store_.enroll(name, c, model_.names().at(static_cast<size_t>(c)), fx_.vector(canvas));
}

std::vector<PersonalDetection> Personalizer::detect(const exporting::NetworkInput& in, float conf, float iou_thr,
                                                    bool consider_coarse) {
  nn::NmsOptions nms;
  nms.conf = conf;
  nms.iou = iou_thr;
  return detect(in, nms, consider_coarse);
}

std::vector<PersonalDetection> Personalizer::detect(const exporting::NetworkInput& in, const nn::NmsOptions& nms,
                                                    bool consider_coarse) {
  check_input(in);
  exporting::ImagePrediction pred = fx_.run(in, nms);
  last_timing_ = {pred.ms_inf, pred.ms_post};
  std::vector<nn::Detection> dets = std::move(pred.on_input);
  ConditionalLearner learner(consider_coarse);
  learner.load(store_.prototypes(consider_coarse));
  std::vector<PersonalDetection> out;
  for (nn::Detection& d : dets) {
    PixelBox b{d.x1, d.y1, d.x2, d.y2};
    PersonalDetection p;
    if (!store_.instances.empty()) {
      const std::vector<float> v = fx_.vector(b);
      p.fine = learner.classify(v, d.cls);
      bool any = false;  // an instance of this coarse class: the score is the best similarity among them
      for (const StoreInstance& s : store_.instances) {
        if (s.coarse != d.cls) continue;
        const float sim = 1.0f - distance(Distance::cos, v.data(), s.mean.data(), store_.dim);
        if (p.fine == kNoFine ? (!any || sim > p.score) : s.fine == p.fine) p.score = sim;
        any = true;
      }
      p.fallback = any && p.fine == kNoFine;
    }
    d.x1 = b.x0, d.y1 = b.y0, d.x2 = b.x1, d.y2 = b.y1;  // oracle-multi rounds the box it pooled
    const StoreInstance* s = p.fine == kNoFine ? nullptr : store_.find_fine(p.fine);
    p.label = s ? s->name : model_.names().at(static_cast<size_t>(d.cls));
    out.push_back(p);
  }
  // Stage 4 of the pipeline: back to the image's pixels.
  exporting::scale_to_image(dets, in.geometry);
  for (size_t i = 0; i < dets.size(); ++i) out[i].det = dets[i];
  return out;
}

}  // namespace auxft::personalize
