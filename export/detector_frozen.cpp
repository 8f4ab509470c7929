// The frozen detector (see detector_frozen.h).
#include "export/detector_frozen.h"

#include "core/autograd/grad_mode.h"

namespace auxft::exporting {
namespace {

// The graph reports its class count, widths and R1 channels as data.
DetectorInfo with_graph_facts(DetectorInfo info, const FrozenModel& m) {
  info.nc = m.nc();
  info.feature_channels = m.feature_channels();
  info.r1_channels = m.r1_channels();
  info.oracle_patch = m.graph().oracle_patch;
  fill_class_names(info.names, info.nc);
  return info;
}

}  // namespace

FrozenDetector::FrozenDetector(FrozenModel model, DetectorInfo file)
    : Detector(with_graph_facts(std::move(file), model)), model_(std::move(model)) {}

DetectorOutput FrozenDetector::forward(const Tensor& x, bool with_r1) {
  NoGradGuard no_grad;
  FrozenOutput o = model_.run(x, with_r1);
  DetectorOutput out;
  out.y = o.y;
  out.feats = o.feats;
  out.r1 = o.r1;
  return out;
}

int64_t FrozenDetector::num_parameters(bool with_translator) const { return model_.num_parameters(with_translator); }

}  // namespace auxft::exporting
