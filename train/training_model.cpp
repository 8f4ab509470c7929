#include "train/training_model.h"

#include <stdexcept>

#include "core/autograd/grad_mode.h"
#include "core/ops/ops.h"
#include "nn/checkpoint_keys.h"
#include "train/distillation_loss.h"

namespace auxft::train {
namespace {

std::vector<Tensor> translate(nn::Translator& translator, const std::vector<Tensor>& feats, const Tensor& oracle) {
  auto R = translator.forward(feats, {oracle.size(2), oracle.size(3)});
  return {R[0], R[1], R[2]};
}

}  // namespace

std::vector<std::string> TrainingModel::loss_names() const {
  std::vector<std::string> names{"box", "cls", "dfl"};
  if (translator) names.push_back("distill");
  return names;
}

std::vector<ModelMetric> TrainingModel::metric_names() const {
  if (!translator) return {};
  return {{"cos_sim", "cos(R1,O)"}};
}

DetectionLossConfig TrainingModel::detection_loss_config() const {
  DetectionLossConfig cfg;
  cfg.nc = yolo->nc();
  return cfg;
}

Tensor TrainingModel::oracle_targets(const TrainBatch& b, bool training) {
  Tensor O = b.oracle;
  if (teacher) {  // the teacher sees exactly the detector's input (auxft.md 2.8)
    NoGradGuard no_grad;
    O = teacher->compute(b.images);
  }
  if (O.defined() && on_targets) on_targets(b.images, O, training);
  return O;
}

ModelLoss TrainingModel::loss(const TrainBatch& b) {
  nn::YoloV8Output out = yolo->forward(b.images);
  DetectionLossResult det = detection_loss(out.maps, b.targets, detection_loss_config());
  const double B = static_cast<double>(b.images.size(0));
  ModelLoss loss;
  loss.total = det.total * (1.0 / B);  // the reference back-propagates yo / batch_per_gpu
  loss.detection = loss.total;
  loss.target_score_sum = det.target_score_sum;
  loss.items = {{"box", det.box}, {"cls", det.cls}, {"dfl", det.dfl}};
  if (translator) {
    const Tensor O = oracle_targets(b, true);
    if (!O.defined())
      throw std::runtime_error("train: distillation needs oracle targets (an online teacher or --oracle-cache)");
    Tensor d = distillation_loss(translate(*translator, out.feats, O), O);
    if (colmap) d = add(d, nn::reconstruction_loss(colmap->reconstruct(O), O));
    loss.items.emplace_back("distill", d.item());
    loss.total = add(loss.total, d);
  }
  return loss;
}

ModelEvaluation TrainingModel::evaluate(const TrainBatch& b) {
  nn::YoloV8Output out = yolo->forward(b.images);
  DetectionLossResult det = detection_loss(out.maps, b.targets, detection_loss_config());
  ModelEvaluation ev;
  ev.losses = {{"box", det.box}, {"cls", det.cls}, {"dfl", det.dfl}};
  const Tensor O = translator ? oracle_targets(b, false) : Tensor();
  if (O.defined()) {
    const std::vector<Tensor> R = translate(*translator, out.feats, O);
    ev.losses.emplace_back("distill", distillation_loss(R, O).item());
    ev.metrics.emplace_back("cos_sim", mean_cosine_similarity(R[0], O));
  }
  ev.predictions = out.y;
  return ev;
}

nn::NamedTensors TrainingModel::state_dict() const {
  nn::NamedTensors all = yolo->state_dict();
  if (translator)
    for (auto& kv : translator->state_dict()) all.push_back(kv);
  if (colmap)
    for (auto& [k, t] : colmap->state_dict()) all.emplace_back(nn::ckpt::kColMapPrefix + k, t);
  return all;
}

void TrainingModel::train(bool on) {
  yolo->train(on);
  if (translator) translator->train(on);
  if (colmap) colmap->train(on);
}

}  // namespace auxft::train
