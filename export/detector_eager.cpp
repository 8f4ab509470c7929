// The training-graph detector (see detector_eager.h).
#include "export/detector_eager.h"

#include <stdexcept>

#include "core/autograd/grad_mode.h"

namespace auxft::exporting {
namespace {

DetectorInfo with_module_facts(DetectorInfo info, const nn::YoloV8& yolo, const nn::Translator* translator) {
  info.arch = yolo.arch();
  info.nc = yolo.nc();
  const auto c = yolo.feature_channels();
  info.feature_channels = {c[0], c[1], c[2]};
  info.r1_channels = translator ? translator->config().oracle_dim : 0;
  fill_class_names(info.names, info.nc);
  return info;
}

}  // namespace

EagerDetector::EagerDetector(std::shared_ptr<nn::YoloV8> yolo, std::shared_ptr<nn::Translator> translator,
                             DetectorInfo file)
    : Detector(yolo ? with_module_facts(std::move(file), *yolo, translator.get())
                    : throw std::invalid_argument("EagerDetector: no YOLOv8 model")),
      yolo_(std::move(yolo)),
      translator_(std::move(translator)) {
  yolo_->eval();
  if (translator_) translator_->eval();
}

DetectorOutput EagerDetector::forward(const Tensor& x, bool with_r1) {
  NoGradGuard no_grad;
  nn::YoloV8Output o = yolo_->forward(x);
  DetectorOutput out;
  out.y = o.y;
  out.feats = o.feats;
  if (with_r1 && translator_) out.r1 = translator_->forward(o.feats, grid(x.size(2)))[0];
  return out;
}

int64_t EagerDetector::num_parameters(bool with_translator) const {
  int64_t n = yolo_->num_parameters();
  if (with_translator && translator_) n += translator_->num_parameters();
  return n;
}

}  // namespace auxft::exporting
