// auxft val: ultralytics' `yolo val` for any model file.
//
//   auxft val --model M --data data.yaml [--split val] [--imgsz N] [--batch 16]
//             [--conf 0.001] [--iou 0.6] [--out runs/val/val] [--exist-ok]
//             [--no-plots] [--workers 2] [--threads 0]
//
// The split is read, letterboxed and batched by the trainer's validation
// source (train/batch_source.h, no augmentation, fixed order), each image runs
// through exporting::load_detector's model (a training checkpoint, an
// `auxft export` file or an ONNX file), and train::Validator scores the NMS
// output exactly as the trainer's validation does (same letterbox, NMS
// settings and matching), so on the weights a run saved `val` repeats the
// run's last results.csv row. Prints the per-class table and the speed per
// image; writes metrics.json, metrics.csv and the validation plots
// (docs/val.md) into the run folder.
#include <chrono>
#include <cstdio>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include "apps/cli_limits.h"
#include "apps/command.h"
#include "core/kernels/parallel.h"
#include "data/yolo_dataset.h"
#include "export/detector.h"
#include "train/batch_source.h"
#include "train/train_options.h"
#include "train/val_report.h"
#include "train/validator.h"
#include "util/progress.h"
#include "util/run_dir.h"

namespace auxft::apps {
namespace {

using Clock = std::chrono::steady_clock;

struct ValArgs {
  std::string model, data, split = "val", out = "runs/val/val";
  int imgsz = 0, batch = 16, workers = 2, threads = 0;
  float conf = 0.001f, iou = static_cast<float>(train::TrainOptions{}.val_iou);
  bool exist_ok = false, no_plots = false, allow_outside_root = false;
};

double ms_since(Clock::time_point t0) { return std::chrono::duration<double, std::milli>(Clock::now() - t0).count(); }

int64_t input_size(const ValArgs& a, const exporting::Detector& model) {
  if (a.imgsz <= 0) return model.imgsz();
  if (a.imgsz != model.imgsz()) {
    if (model.info().fixed_input)
      throw std::invalid_argument("--imgsz " + std::to_string(a.imgsz) + ": " + a.model + " takes only " +
                                  std::to_string(model.imgsz()) + " x " + std::to_string(model.imgsz()));
    std::fprintf(stderr, "val: --imgsz %d overrides the model's %lld\n", a.imgsz, static_cast<long long>(model.imgsz()));
  }
  if (a.imgsz % 32 != 0) throw std::invalid_argument("--imgsz " + std::to_string(a.imgsz) + ": must be a multiple of 32");
  return a.imgsz;
}

// Row i of a [B, 3, S, S] batch as its own [1, 3, S, S] tensor.
Tensor batch_row(const Tensor& images, int64_t i) {
  const int64_t per = images.numel() / images.size(0);
  Tensor row = Tensor::empty({1, images.size(1), images.size(2), images.size(3)});
  std::memcpy(row.data<float>(), images.data<float>() + i * per, static_cast<size_t>(per) * sizeof(float));
  return row;
}

void run_val(const ValArgs& a) {
  if (a.threads > 0) set_num_threads(a.threads);
  const std::unique_ptr<exporting::Detector> model = exporting::load_detector(a.model);
  const data::DataYaml yaml = data::DataYaml::load(a.data, {.allow_outside_root = a.allow_outside_root});
  std::string split = a.split;
  if (!yaml.has_split(split)) {
    if (split != "val" || !yaml.has_split("train")) throw std::invalid_argument(a.data + ": no split '" + split + "'");
    std::fprintf(stderr, "val: %s has no 'val' split; validating 'train' (as the trainer does)\n", a.data.c_str());
    split = "train";
  }
  std::vector<std::string> names = yaml.names;
  if (static_cast<int64_t>(names.size()) != model->nc())
    std::fprintf(stderr, "val: warning: %s has %lld classes, %s names %zu\n", a.model.c_str(),
                 static_cast<long long>(model->nc()), a.data.c_str(), names.size());
  exporting::fill_class_names(names, model->nc());

  train::TrainOptions src_opt;  // the trainer's validation source: no augmentation, no teacher
  src_opt.data = a.data;
  src_opt.allow_outside_root = a.allow_outside_root;
  src_opt.imgsz = input_size(a, *model);
  src_opt.batch = a.batch;
  src_opt.workers = a.workers;
  src_opt.distill = false;
  src_opt.oracle_cache.clear();
  const std::unique_ptr<train::BatchSource> src = train::make_batch_source(src_opt, split, false);

  train::ValidatorOptions vo;
  vo.nms.conf = a.conf;
  vo.nms.iou = a.iou;
  vo.nms.multi_label = src_opt.val_multi_label;
  vo.names = names;
  vo.plots = !a.no_plots;
  train::Validator val(vo);
  std::fprintf(stderr, "val: %s (%s, nc=%lld) on %s '%s', %lld images at %lld\n", a.model.c_str(),
               model->arch().c_str(), static_cast<long long>(model->nc()), a.data.c_str(), split.c_str(),
               static_cast<long long>(src->images()), static_cast<long long>(src_opt.imgsz));

  double ms_pre = 0, ms_inf = 0, ms_nms = 0;
  src->start_epoch(0);
  train::TrainBatch b;
  Progress bar("val", src->batches_per_epoch());
  int64_t done = 0;
  for (auto t0 = Clock::now(); src->next(b); t0 = Clock::now()) {
    ms_pre += ms_since(t0);
    std::vector<std::vector<nn::Detection>> dets;
    for (int64_t i = 0; i < b.images.size(0); ++i) {
      const auto t1 = Clock::now();
      const Tensor y = model->forward(batch_row(b.images, i), false).y;
      const auto t2 = Clock::now();
      ms_inf += std::chrono::duration<double, std::milli>(t2 - t1).count();
      dets.push_back(nn::non_max_suppression(y, vo.nms).at(0));
      ms_nms += ms_since(t2);
    }
    val.add_detections(dets, b);
    bar.update(++done);
  }
  bar.finish();
  if (val.num_images() == 0) throw std::runtime_error(a.data + ": split '" + split + "' gave no readable image");

  const train::ApResult r = val.compute();
  const std::vector<train::ValRow> rows = train::val_rows(r, val);
  train::print_val_table(stdout, rows, true);
  const double n = static_cast<double>(val.num_images());
  std::printf("Speed: %.1fms preprocess, %.1fms inference, %.1fms NMS per image at shape (1, 3, %lld, %lld)\n",
              ms_pre / n, ms_inf / n, ms_nms / n, static_cast<long long>(src_opt.imgsz),
              static_cast<long long>(src_opt.imgsz));
  const std::filesystem::path dir = util::increment_run_dir(a.out, a.exist_ok);
  std::filesystem::create_directories(dir);
  train::write_val_metrics(dir, rows,
                           {{"fitness", 0.1 * r.map50 + 0.9 * r.map50_95}, {"mAP75", r.map75},
                            {"imgsz", static_cast<double>(src_opt.imgsz)}, {"conf", a.conf}, {"iou", a.iou},
                            {"speed_preprocess_ms", ms_pre / n}, {"speed_inference_ms", ms_inf / n},
                            {"speed_nms_ms", ms_nms / n}});
  if (vo.plots) val.save_plots(dir, r);
  std::printf("Results saved to %s\n", dir.string().c_str());
}

void setup_val(CLI::App& root) {
  auto args = std::make_shared<ValArgs>();
  CLI::App* cmd = root.add_subcommand(
      "val", "Validate a model on a data.yaml split: per-class P, R, mAP50, mAP50-95, speed, plots (as `yolo val`)");
  cmd->add_option("--model", args->model,
                  "Model file: a training checkpoint (last/best.safetensors), an `auxft export` file or an .onnx")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--data", args->data, "data.yaml of the data set")->required()->check(CLI::ExistingFile);
  cmd->add_option("--split", args->split, "Split to validate (val falls back to train when absent, as the trainer)")
      ->capture_default_str();
  cmd->add_option("--imgsz", args->imgsz, "Input size, 32..4096, rounded up to a multiple of 32 (default: the model's training size)")
      ->transform(StrideImageSize());
  cmd->add_option("--batch", args->batch, "Images per batch of the loader")
      ->capture_default_str()
      ->check(IntRange(1, kMaxBatch));
  cmd->add_option("--conf", args->conf, "NMS confidence threshold (the trainer's validation: 0.001)")
      ->capture_default_str()
      ->check(RealRange(0, 1));
  cmd->add_option("--iou", args->iou, "NMS IoU threshold (default: the trainer's --val-iou default)")
      ->capture_default_str()
      ->check(RealRange(0, 1));
  cmd->add_option("--out", args->out, "Run folder (val, val2, ... when it exists)")->capture_default_str();
  cmd->add_flag("--exist-ok", args->exist_ok, "Write into --out even if it exists");
  cmd->add_flag("--no-plots", args->no_plots, "Skip the curves, confusion matrices and batch mosaics");
  cmd->add_flag("--allow-outside-root", args->allow_outside_root,
                "Allow data.yaml splits and image-list entries outside the dataset root (path:); refused by default");
  cmd->add_option("--workers", args->workers, "Data-loader threads")->capture_default_str()->check(ThreadCount);
  cmd->add_option("--threads", args->threads, "CPU threads (default: all)")->check(ThreadCount);
  cmd->callback([args] { run_val(*args); });
}

}  // namespace

AUXFT_REGISTER_COMMAND(val, setup_val);

}  // namespace auxft::apps
