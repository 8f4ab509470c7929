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

Personalizer::Personalizer(AuxftModel& model, const FeatureOptions& features, PrototypeStore& store, int imgsz,
                           nn::Oracle* oracle)
    : model_(model), fx_(model, features, oracle), store_(store),
      imgsz_(imgsz > 0 ? imgsz : static_cast<int>(model.imgsz)) {
  const std::string hash = util::sha256_file(model.path);
  if (store_.instances.empty()) {
    store_.model_sha256 = hash;
    store_.features = to_string(features.kind);
    store_.pool = to_string(fx_.options().pool);
    store_.dim = fx_.dim();
    return;
  }
  if (store_.model_sha256 != hash)
    throw std::runtime_error("the prototype store was made with another model (sha256 " + store_.model_sha256 +
                             "), not " + model.path + " (" + hash + "): its vectors do not apply");
  if (store_.features != to_string(features.kind) || store_.dim != fx_.dim())
    throw std::runtime_error("the prototype store holds " + store_.features + " features of dim " +
                             std::to_string(store_.dim) + ", not " + to_string(features.kind) + " (dim " +
                             std::to_string(fx_.dim()) + ")");
}

const StoreInstance& Personalizer::enroll(const cv::Mat& bgr, const PixelBox& box, const std::string& name,
                                          std::optional<int> coarse) {
  if (!(box.x1 > box.x0 && box.y1 > box.y0) || box.x1 < 0 || box.y1 < 0 || box.x0 > bgr.cols || box.y0 > bgr.rows)
    throw std::invalid_argument("enroll: box (" + std::to_string(box.x0) + ", " + std::to_string(box.y0) + ", " +
                                std::to_string(box.x1) + ", " + std::to_string(box.y1) + ") is empty or outside the " +
                                std::to_string(bgr.cols) + "x" + std::to_string(bgr.rows) + " image");
  const PreparedImage img = prepare_image(bgr, imgsz_);
  const std::vector<nn::Detection> dets = fx_.run(img.x, query_nms_options());
  PixelBox canvas = original_to_canvas(box, img.lb);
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
  return store_.enroll(name, c, model_.names.at(static_cast<size_t>(c)), fx_.vector(canvas));
}

std::vector<PersonalDetection> Personalizer::detect(const cv::Mat& bgr, float conf, float iou_thr,
                                                    bool consider_coarse) {
  const PreparedImage img = prepare_image(bgr, imgsz_);
  nn::NmsOptions nms;
  nms.conf = conf;
  nms.iou = iou_thr;
  const std::vector<nn::Detection> dets = fx_.run(img.x, nms);
  ConditionalLearner learner(consider_coarse);
  learner.load(store_.prototypes(consider_coarse));
  std::vector<PersonalDetection> out;
  for (const nn::Detection& d : dets) {
    PixelBox b{d.x1, d.y1, d.x2, d.y2};
    PersonalDetection p;
    p.fine = store_.instances.empty() ? kNoFine : learner.classify(fx_.vector(b), d.cls);
    const PixelBox o = canvas_to_original(b, img.lb);
    p.det = d;
    p.det.x1 = o.x0, p.det.y1 = o.y0, p.det.x2 = o.x1, p.det.y2 = o.y1;
    const StoreInstance* s = p.fine == kNoFine ? nullptr : store_.find_fine(p.fine);
    p.label = s ? s->name : model_.names.at(static_cast<size_t>(d.cls));
    out.push_back(p);
  }
  return out;
}

}  // namespace auxft::personalize
