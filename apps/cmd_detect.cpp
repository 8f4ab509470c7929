// auxft detect: run a YOLOv8 safetensors model on an image or a folder.
//
//   auxft detect --weights W.safetensors --source IMG|DIR [--imgsz 640]
//                [--conf 0.25] [--iou 0.7] [--names names.yaml]
//                [--out runs/detect/exp] [--exist-ok] [--save-raw FILE.npy]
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

#include "apps/command.h"
#include "core/kernels/parallel.h"
#include "data/names.h"
#include "export/predict.h"
#include "util/run_dir.h"

namespace auxft::apps {
namespace {

struct DetectArgs {
  std::string weights, source, names, out = "runs/detect/exp", save_raw;
  int imgsz = 640;
  float conf = 0.25f, iou = 0.7f;
  int max_det = 300;
  bool exist_ok = false, rect = false, agnostic = false;
  int threads = 0;
};

void run_detect(const DetectArgs& a) {
  if (a.threads > 0) set_num_threads(a.threads);
  const std::unique_ptr<exporting::Detector> model = exporting::load_detector(a.weights);
  exporting::PredictOptions opt;
  opt.imgsz = a.imgsz;
  opt.rect = a.rect;
  opt.nms.conf = a.conf;
  opt.nms.iou = a.iou;
  opt.nms.max_det = a.max_det;
  opt.nms.agnostic = a.agnostic;
  opt.save_raw = a.save_raw;
  // Names: --names, else the weights' metadata, else class<i>.
  opt.names = !a.names.empty() ? data::read_names_yaml(a.names) : model->names();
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
  cmd->add_option("--weights", args->weights, "Model weights (.safetensors, ultralytics names)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--source", args->source, "An image file or a folder of images")->required();
  cmd->add_option("--imgsz", args->imgsz, "Network input size (square, multiple of 32)")->capture_default_str();
  cmd->add_option("--conf", args->conf, "Confidence threshold (scores strictly above)")->capture_default_str();
  cmd->add_option("--iou", args->iou, "NMS IoU threshold")->capture_default_str();
  cmd->add_option("--max-det", args->max_det, "Maximum detections per image")->capture_default_str();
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
  cmd->callback([args] { run_detect(*args); });
}

}  // namespace

AUXFT_REGISTER_COMMAND(detect, setup_detect);

}  // namespace auxft::apps
