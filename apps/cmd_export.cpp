// auxft export: fold BatchNorms and write the frozen inference model.
//
//   auxft export --weights runs/train/exp/weights/best.safetensors --out model.auxft.safetensors
//                [--format safetensors|onnx] [--imgsz N] [--check] [--force]
//
// The output keeps the YOLOv8 convolutions (BN folded, biased) and the
// Translator convolutions that produce R1, with the metadata listed in
// export/export_model.h; --format onnx writes the ONNX graph of
// export/onnx_writer.h (fixed input size). --check (safetensors) runs the frozen model and the training
// graph on a random image and prints the largest output difference.
//
// The checkpoint is checked before anything is folded (export/checkpoint_model.h):
// metadata within bounds and agreeing with the tensors, every tensor loaded
// strictly into the model the metadata describes. --out never names the
// checkpoint itself (any path to it, hard links included), and never an
// existing training checkpoint or weights file unless --force; an earlier
// export or ONNX file is simply replaced.
#include <cmath>
#include <cstdio>
#include <memory>
#include <string>

#include "apps/command.h"
#include "core/autograd/grad_mode.h"
#include "core/random.h"
#include "export/checkpoint_model.h"
#include "export/export_model.h"
#include "export/onnx_writer.h"
#include "export/detector.h"

namespace auxft::apps {
namespace {

struct ExportArgs {
  std::string weights, out, format = "safetensors";
  int64_t imgsz = 0;
  bool check = false, force = false;
};

double max_abs_diff(const Tensor& a, const Tensor& b) {
  const auto va = a.to_vector(), vb = b.to_vector();
  double m = 0;
  for (size_t i = 0; i < va.size(); ++i) m = std::max(m, std::fabs(va[i] - vb[i]));
  return m;
}

void run_export(const ExportArgs& a) {
  if (a.imgsz != 0 && (a.imgsz < 32 || a.imgsz > exporting::kMaxImageSize || a.imgsz % 32))
    throw std::invalid_argument("--imgsz " + std::to_string(a.imgsz) + ": expected a multiple of 32 in [32, " +
                                std::to_string(exporting::kMaxImageSize) + "]");
  if (a.format == "onnx") {
    exporting::check_export_destination(a.weights, a.out, a.force);
    const exporting::FoldedModel f = exporting::fold_checkpoint(a.weights);
    const exporting::FrozenGraph g = exporting::graph_from_folded(f);
    const int64_t S = a.imgsz > 0 ? a.imgsz : util::parse_int64(util::lookup(f.metadata, "imgsz", a.weights + ": metadata"), a.weights + ": metadata 'imgsz'");
    exporting::write_onnx(a.out, g, S, S, f.metadata);
    std::printf("%s -> %s: ONNX (IR 7, opset 13), images [1, 3, %lld, %lld] -> output0 [1, %lld, A]%s, %lld BatchNorms folded\n",
                a.weights.c_str(), a.out.c_str(), static_cast<long long>(S), static_cast<long long>(S),
                static_cast<long long>(4 + g.nc), g.r1 >= 0 ? " + r1" : "", static_cast<long long>(f.folded));
    return;
  }
  if (a.format != "safetensors") throw std::invalid_argument("--format " + a.format + ": expected safetensors or onnx");
  const exporting::ExportSummary s = exporting::export_safetensors(a.weights, a.out, a.force);
  std::printf("%s -> %s: %lld tensors, %lld parameters (%.2f MB fp32), %lld BatchNorms folded\n", a.weights.c_str(),
              s.out.c_str(), static_cast<long long>(s.tensors), static_cast<long long>(s.parameters),
              4.0 * static_cast<double>(s.parameters) / 1e6, static_cast<long long>(s.folded));
  for (const char* k : {"arch", "nc", "imgsz", "strides", "translator", "resample", "oracle", "source_sha256"})
    std::printf("  %-13s %s\n", k, s.metadata.count(k) ? s.metadata.at(k).c_str() : "(not set)");  // an older export may lack a key
  if (!a.check) return;
  const std::unique_ptr<exporting::Detector> ref = exporting::load_detector(a.weights);
  exporting::LoadedFrozen fz = exporting::load_frozen(a.out);
  const int64_t S = util::parse_int64(util::lookup(s.metadata, "imgsz", s.out + ": metadata"), s.out + ": metadata 'imgsz'");
  Generator g(0);
  const Tensor x = Tensor::rand({1, 3, S, S}, g, 0.0, 1.0);
  NoGradGuard ng;
  const exporting::DetectorOutput y = ref->forward(x, true);
  const exporting::FrozenOutput o = fz.model.run(x);
  std::printf("check at %lldx%lld: max |frozen - training graph| y %.3g", static_cast<long long>(S),
              static_cast<long long>(S), max_abs_diff(o.y, y.y));
  if (y.r1.defined() && o.r1.defined()) std::printf(", R1 %.3g", max_abs_diff(o.r1, y.r1));
  std::printf("\n");
}

void setup_export(CLI::App& root) {
  auto a = std::make_shared<ExportArgs>();
  CLI::App* cmd = root.add_subcommand("export", "Export a trained model for inference (BatchNorm folded)");
  cmd->add_option("--weights", a->weights, "training checkpoint (.safetensors)")->required()->check(CLI::ExistingFile);
  cmd->add_option("--out", a->out, "output file")->required();
  cmd->add_option("--format", a->format, "safetensors | onnx")->capture_default_str();
  cmd->add_option("--imgsz", a->imgsz, "ONNX input size (default: the checkpoint's imgsz)");
  cmd->add_flag("--check", a->check, "compare the frozen model with the training graph on a random image");
  cmd->add_flag("--force", a->force, "replace --out even when it is another training checkpoint or weights file");
  cmd->callback([a] { run_export(*a); });
}

}  // namespace

AUXFT_REGISTER_COMMAND(export, setup_export);

}  // namespace auxft::apps
