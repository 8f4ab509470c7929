// auxft detect: run a YOLOv8 safetensors model on images or videos.
//
//   auxft detect --weights W.safetensors|W.onnx --source IMG|DIR [--imgsz N]
//                [--conf 0.25] [--iou 0.7] [--names names.yaml]
//                [--out runs/detect/exp] [--exist-ok] [--save-raw FILE.npy]
//                [--classes 0 2] [--save-crop] [--line-width N]
// --source: an image, video, folder, glob or .txt list (export/predict_source.h).
//
// Per image, as ultralytics predict (spec 8, ecosystem 1.9): letterbox
// (square imgsz by default, --rect for the minimal stride-32 rectangle),
// BGR->RGB /255, eval-mode forward under no-grad, NMS (conf, iou, per class,
// max_det), boxes scaled back to the image. Writes <out>/<image name> with
// the boxes drawn, <out>/labels/<stem>.txt with "class cx cy w h conf"
// (normalised) rows, and with --save-raw the head output [1, 4 + nc, N]
// float32 (xywh in input pixels, class probabilities: the ONNX export's
// layout). An unreadable image, or one too thin to letterbox (4000x1), is
// reported by name and skipped; the rest go on. The exit code is non-zero only
// when no image at all could be processed. The weights load through
// exporting::load_detector (export/detector.h): YOLOv8 weights, a training
// checkpoint or an `auxft export` file.
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "apps/cli_limits.h"
#include "apps/command.h"
#include "core/kernels/parallel.h"
#include "data/names.h"
#include "export/predict.h"
#include "nn/module.h"
#include "util/run_dir.h"

namespace auxft::apps {
namespace {

struct DetectArgs {
  std::string weights, source, names, out = "runs/detect/exp", save_raw;
  int imgsz = 0;  // 0: the model file's (640 when it does not say)
  float conf = 0.25f, iou = 0.7f;
  int max_det = 300;
  std::vector<int> classes;                 // --classes: keep only these
  int line_width = 0;                       // --line-width (0: from the image size)
  bool save_crop = false;
  bool exist_ok = false, rect = false, agnostic = false;
  int threads = 0;
  bool verbose = false;
};

// --imgsz, else the model file's. An explicit size that differs from the
// file's gets a note; a fixed-size ONNX graph refuses it (and --rect).
int detect_imgsz(const DetectArgs& a, const exporting::Detector& m) {
  const int file = static_cast<int>(m.imgsz());
  const bool fixed = m.info().fixed_input;
  if (a.rect && fixed)
    throw std::invalid_argument("--rect: " + a.weights + " is an ONNX model of fixed input " + std::to_string(file) +
                                "x" + std::to_string(file));
  if (a.imgsz <= 0 || a.imgsz == file) return file;
  if (fixed)
    throw std::invalid_argument("--imgsz " + std::to_string(a.imgsz) + ": " + a.weights + " is an ONNX model of fixed input " +
                                std::to_string(file) + "x" + std::to_string(file) + " (export it again with --imgsz " +
                                std::to_string(a.imgsz) + ")");
  if (a.imgsz % 32) throw std::invalid_argument("--imgsz " + std::to_string(a.imgsz) + ": expected a multiple of 32");
  if (m.info().metadata.count("imgsz")) std::printf("note: --imgsz %d overrides the model's %d\n", a.imgsz, file);
  return a.imgsz;
}

void run_detect(const DetectArgs& a) {
  if (a.threads > 0) set_num_threads(a.threads);
  nn::set_verbose_load_errors(a.verbose);
  const std::unique_ptr<exporting::Detector> model = exporting::load_detector(a.weights);
  exporting::PredictOptions opt;
  opt.imgsz = detect_imgsz(a, *model);
  opt.rect = a.rect;
  opt.nms.conf = a.conf;
  opt.nms.iou = a.iou;
  opt.nms.max_det = a.max_det;
  opt.nms.agnostic = a.agnostic;
  opt.save_raw = a.save_raw;
  opt.nms.classes = a.classes;
  opt.line_width = a.line_width;
  opt.save_crop = a.save_crop;
  // Names: --names, else the weights' metadata, else class<i>.
  opt.names = !a.names.empty() ? data::read_names_yaml(a.names) : model->names();
  if (!a.names.empty()) std::printf("note: --names %s overrides the model's class names\n", a.names.c_str());
  exporting::fill_class_names(opt.names, model->nc());
  const auto files = exporting::list_sources(a.source);
  opt.out = util::increment_run_dir(a.out, a.exist_ok);
  std::printf("%s: %s nc=%lld, %zu image(s)\n", a.weights.c_str(), model->arch().c_str(),
              static_cast<long long>(model->nc()), files.size());

  const exporting::PredictSummary s = exporting::predict_files(*model, files, opt);
  if (s.done > 0)
    std::printf("Speed: %.1fms preprocess, %.1fms inference, %.1fms postprocess per image at shape (1, 3, %lld, %lld)\n",
                s.ms_pre / s.done, s.ms_inf / s.done, s.ms_post / s.done, static_cast<long long>(s.last_h),
                static_cast<long long>(s.last_w));
  std::printf("Results saved to %s\n%d labels saved to %s\n", opt.out.string().c_str(), s.done,
              (opt.out / "labels").string().c_str());
  if (!s.skipped.empty()) {
    std::fprintf(stderr, "%zu image(s) skipped:\n", s.skipped.size());
    for (const std::string& why : s.skipped) std::fprintf(stderr, "  %s\n", why.c_str());
  }
  if (s.done == 0) throw std::runtime_error("no image could be read");
}

void setup_detect(CLI::App& root) {
  auto args = std::make_shared<DetectArgs>();
  CLI::App* cmd = root.add_subcommand("detect", "Detect objects with a YOLOv8 safetensors model (image or folder)");
  cmd->add_option("--weights", args->weights,
                  "Model: a training checkpoint, an `auxft export` file, YOLOv8 weights (.safetensors) or an .onnx")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--source", args->source,
                  "An image, a video, a folder, a quoted glob ('imgs/*.jpg') or a .txt list of those (one per line)")
      ->required();
  cmd->add_option("--classes", args->classes, "Keep only these class ids (e.g. --classes 0 2)")
      ->check(IntRange(0, kMaxClassId));
  cmd->add_flag("--save-crop", args->save_crop, "Save each box's crop to <out>/crops/<class>/<stem>.jpg");
  cmd->add_option("--line-width", args->line_width, "Box line width in pixels (default: from the image size)")
      ->check(IntRange(1, kMaxLineWidth));
  cmd->add_option("--imgsz", args->imgsz,
                  "Network input size (square, 32..4096, rounded up to a multiple of 32; default: the model file's imgsz, "
                  "else 640)")
      ->transform(StrideImageSize());
  cmd->add_option("--conf", args->conf, "Confidence threshold (scores strictly above), 0..1")
      ->capture_default_str()
      ->check(RealRange(0, 1));
  cmd->add_option("--iou", args->iou, "NMS IoU threshold, 0..1")->capture_default_str()->check(RealRange(0, 1));
  cmd->add_option("--max-det", args->max_det, "Maximum detections per image")
      ->capture_default_str()
      ->check(IntRange(1, kMaxDetections));
  cmd->add_option("--names", args->names,
                  "Class names: a yaml list/map, or a data.yaml with names: (default: the weights' "
                  "auxft.names metadata, else class<i>)")
      ->check(CLI::ExistingFile);
  cmd->add_option("--out", args->out, "Output folder (exp, exp2, ... when it exists)")->capture_default_str();
  cmd->add_flag("--exist-ok", args->exist_ok, "Write into --out even if it exists");
  cmd->add_option("--save-raw", args->save_raw,
                  "Save the raw head output [1, 4+nc, N] float32 to FILE.npy (FILE_<stem>.npy per image for a folder)");
  cmd->add_flag("--rect", args->rect, "Letterbox to the minimal stride-32 rectangle instead of the imgsz square");
  cmd->add_flag("--agnostic-nms", args->agnostic, "Class-agnostic NMS");
  cmd->add_option("--threads", args->threads, "CPU threads (default: all)")->check(ThreadCount);
  cmd->add_flag("--verbose", args->verbose, "On a model file that does not match its model, list every tensor name");
  cmd->callback([args] { run_detect(*args); });
}

}  // namespace

AUXFT_REGISTER_COMMAND(detect, setup_detect);

}  // namespace auxft::apps
