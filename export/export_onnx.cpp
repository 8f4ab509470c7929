// ONNX export and its check (see export_onnx.h).
#include "export/export_onnx.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "core/autograd/grad_mode.h"
#include "core/ops/ops.h"
#include "core/random.h"
#include "export/detector_onnx.h"
#include "export/model_file.h"
#include "export/onnx_writer.h"

namespace auxft::exporting {
namespace {

int64_t anchor_count(int64_t S) {
  int64_t a = 0;
  for (int64_t s : {8, 16, 32}) a += (S / s) * (S / s);
  return a;
}

}  // namespace

OnnxExportSummary export_onnx(const std::string& weights, const std::string& out, int64_t imgsz, bool force) {
  if (sniff_model_file(weights) != ModelFileType::safetensors)
    throw std::runtime_error(weights + ": " + describe_model_file(weights) +
                             ", but --weights expects a training checkpoint or an `auxft export` .safetensors file");
  check_export_destination(weights, out, force);
  const FoldedModel f = fold_checkpoint(weights);
  const FrozenGraph g = graph_from_folded(f);
  const nn::CheckpointMeta meta = nn::CheckpointMeta::from_map(f.metadata, weights + ": metadata");
  OnnxExportSummary s;
  s.out = out;
  s.imgsz = imgsz > 0 ? imgsz : meta.imgsz;
  s.nc = g.nc;
  s.anchors = anchor_count(s.imgsz);
  s.r1 = g.r1 >= 0;
  s.folded = f.folded;
  s.metadata = f.metadata;
  // The graph is fixed-size: its metadata says the size it takes.
  s.metadata[nn::ckpt::kImgsz] = std::to_string(s.imgsz);
  write_onnx(out, g, s.imgsz, s.imgsz, s.metadata);
  return s;
}

OutputDiff output_diff(const Tensor& got, const Tensor& want) {
  if (got.shape() != want.shape())
    throw std::runtime_error("export --check: shapes differ: " + shape_str(got.shape()) + " vs " + shape_str(want.shape()));
  const auto a = got.to_vector(), b = want.to_vector();
  OutputDiff d;
  d.max = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    d.max = std::max(d.max, std::fabs(a[i] - b[i]));
    d.magnitude = std::max(d.magnitude, std::fabs(b[i]));
  }
  d.bound = 1e-4 * std::max(1.0, d.magnitude);
  return d;
}

OnnxCheck check_onnx(const std::string& onnx, Detector& reference, int64_t imgsz) {
  const std::unique_ptr<OnnxDetector> net = OnnxDetector::load(onnx);
  Generator gen(0);
  const Tensor x = Tensor::rand({1, 3, imgsz, imgsz}, gen, 0.0, 1.0);
  NoGradGuard ng;
  const DetectorOutput want = reference.forward(x, true);
  const DetectorOutput got = net->forward(x, true);
  OnnxCheck c;
  const int64_t rows = want.y.size(1);
  c.boxes = output_diff(narrow(got.y, 1, 0, 4), narrow(want.y, 1, 0, 4));
  c.scores = output_diff(narrow(got.y, 1, 4, rows - 4), narrow(want.y, 1, 4, rows - 4));
  if (got.r1.defined() && want.r1.defined()) c.r1 = output_diff(got.r1, want.r1);
  if (got.feats.size() == 3 && want.feats.size() == 3)
    for (size_t i = 0; i < 3; ++i) {
      const OutputDiff d = output_diff(got.feats[i], want.feats[i]);
      if (d.max > c.feats.max) c.feats = d;
    }
  return c;
}

}  // namespace auxft::exporting
