// auxft export: fold BatchNorms and write the frozen inference model.
//
//   auxft export --weights runs/train/exp/weights/best.safetensors --out model.auxft.safetensors|model.onnx
//                [--format safetensors|onnx] [--imgsz N] [--check] [--force] [--verbose]
//
// The output keeps the YOLOv8 convolutions (BN folded, biased) and the
// Translator convolutions that produce R1, with the metadata listed in
// export/export_model.h; --format onnx writes the ONNX graph of
// export/onnx_writer.h (fixed input size); without --format, an --out ending
// in .onnx means onnx. --check runs the written file (the frozen runtime, or
// OpenCV DNN for ONNX) and the source model on a random image and prints the
// largest output difference (ONNX: fails above the bound of export/export_onnx.h).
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

#include "apps/cli_limits.h"
#include "apps/command.h"
#include "core/autograd/grad_mode.h"
#include "core/random.h"
#include "export/checkpoint_model.h"
#include "export/export_model.h"
#include "export/detector.h"
#include "export/export_onnx.h"
#include "export/model_file.h"
#include "nn/module.h"
#include "util/atomic_file.h"

namespace auxft::apps {
namespace {

struct ExportArgs {
  std::string weights, out, format;  // format "": from --out's extension
  int64_t imgsz = 0;
  bool check = false, force = false, verbose = false;
};

double max_abs_diff(const Tensor& a, const Tensor& b) {
  const auto va = a.to_vector(), vb = b.to_vector();
  double m = 0;
  for (size_t i = 0; i < va.size(); ++i) m = std::max(m, std::fabs(va[i] - vb[i]));
  return m;
}

bool ends_with(const std::string& s, const std::string& tail) {
  return s.size() >= tail.size() && s.compare(s.size() - tail.size(), tail.size(), tail) == 0;
}

// --format, else onnx for an --out ending in .onnx, else safetensors; an
// explicit --format that contradicts the extension is refused.
std::string pick_format(const ExportArgs& a) {
  const bool onnx_name = ends_with(a.out, ".onnx");
  if (a.format.empty()) return onnx_name ? "onnx" : "safetensors";
  if (a.format != "safetensors" && a.format != "onnx")
    throw std::invalid_argument("--format " + a.format + ": expected safetensors or onnx");
  if (onnx_name && a.format != "onnx")
    throw std::invalid_argument("--out " + a.out + " ends in .onnx but --format is " + a.format +
                                ": drop --format or name the file .safetensors");
  if (ends_with(a.out, ".safetensors") && a.format != "safetensors")
    throw std::invalid_argument("--out " + a.out + " ends in .safetensors but --format is " + a.format +
                                ": drop --format or name the file .onnx");
  return a.format;
}

void run_onnx_export(const ExportArgs& a) {
  const exporting::OnnxExportSummary s = exporting::export_onnx(a.weights, a.out, a.imgsz, a.force);
  std::printf("%s -> %s: ONNX (IR 7, opset 13), images [1, 3, %lld, %lld] -> output0 [1, %lld, %lld]%s + p3, p4, p5, "
              "%lld BatchNorms folded\n",
              a.weights.c_str(), a.out.c_str(), static_cast<long long>(s.imgsz), static_cast<long long>(s.imgsz),
              static_cast<long long>(4 + s.nc), static_cast<long long>(s.anchors), s.r1 ? " + r1" : "",
              static_cast<long long>(s.folded));
  if (!a.check) return;
  const std::unique_ptr<exporting::Detector> ref = exporting::load_detector(a.weights);
  const exporting::OnnxCheck c = exporting::check_onnx(a.out, *ref, s.imgsz);
  std::printf("check at %lldx%lld: max |OpenCV DNN - %s|: boxes %.3g, scores %.3g", static_cast<long long>(s.imgsz),
              static_cast<long long>(s.imgsz), ref->info().file_kind.c_str(), c.boxes.max, c.scores.max);
  if (c.r1.max >= 0) std::printf(", r1 %.3g", c.r1.max);
  if (c.feats.max >= 0) std::printf(", p3-p5 %.3g", c.feats.max);
  std::printf(" (bound: 1e-4 of each output's largest value, at least 1e-4)\n");
  auto check = [&](const char* name, const exporting::OutputDiff& d) {
    if (!d.ok())
      throw std::runtime_error("export --check: " + a.out + " " + name + " differs from " + a.weights + " by " +
                               std::to_string(d.max) + ", above the bound " + std::to_string(d.bound));
  };
  check("boxes", c.boxes);
  check("scores", c.scores);
  check("r1", c.r1);
  check("p3-p5", c.feats);
}

void run_export(const ExportArgs& a) {
  nn::set_verbose_load_errors(a.verbose);
  if (a.imgsz != 0 && (a.imgsz < 32 || a.imgsz > exporting::kMaxImageSize || a.imgsz % 32))
    throw std::invalid_argument("--imgsz " + std::to_string(a.imgsz) + ": expected a multiple of 32 in [32, " +
                                std::to_string(exporting::kMaxImageSize) + "]");
  if (exporting::sniff_model_file(a.weights) != exporting::ModelFileType::safetensors)
    throw std::invalid_argument(a.weights + ": " + exporting::describe_model_file(a.weights) +
                                ", but --weights expects a training checkpoint or an `auxft export` .safetensors file");
  const std::string format = pick_format(a);
  util::remove_stale_temp_files_of(a.out);  // a killed export's half-written file (issue 15 item 4)
  if (format == "onnx") return run_onnx_export(a);
  if (a.imgsz != 0) std::printf("note: --imgsz only sizes an ONNX graph; the .safetensors export runs at any size\n");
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
  cmd->add_option("--weights", a->weights, "training checkpoint or `auxft export` file (.safetensors)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--out", a->out, "output file (.onnx: an ONNX graph, else the frozen .safetensors)")->required();
  cmd->add_option("--format", a->format, "safetensors | onnx (default: from --out's extension)");
  cmd->add_option("--imgsz", a->imgsz, "ONNX input size, 32..4096, rounded up to a multiple of 32 (default: the checkpoint's imgsz)")
      ->transform(StrideImageSize());
  cmd->add_flag("--check", a->check,
                "run the written file (frozen runtime, or OpenCV DNN for ONNX) against the source model on a random "
                "image, print the largest difference and fail above the bound (docs/export.md)");
  cmd->add_flag("--verbose", a->verbose, "on a checkpoint that does not match its model, list every tensor name");
  cmd->add_flag("--force", a->force, "replace --out even when it is another training checkpoint or weights file");
  cmd->callback([a] { run_export(*a); });
}

}  // namespace

AUXFT_REGISTER_COMMAND(export, setup_export);

}  // namespace auxft::apps
