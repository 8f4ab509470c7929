// auxft personalize: enroll personal instances and detect them, no retraining.
//
//   auxft personalize enroll --model M --store PROTOS.json --image IMG
//                            (--box x0,y0,x1,y1 --name "my mug" | --labels IMG.txt [--fine-names names.yaml])
//                            [--coarse ID] [--features auxft|last|concat]
//   auxft personalize detect --model M --store PROTOS.json --source IMG|DIR --out DIR
//                            [--conf 0.25] [--iou 0.7] [--coarse]
//
// --box is in the image's pixels. --labels reads a YOLO label file whose
// class ids are fine (instance) ids: each box is enrolled as the fine name
// (--fine-names) or "instance<id>". The coarse class is --coarse, else the
// detector's prediction for the box. The store is rewritten atomically after
// each enrolment run, under a lock on "<store>.lock" held from the read to
// the write (concurrent runs lose nothing), and validated when read. detect writes <out>/<image>
// with the boxes labelled by personal name (or coarse class name) and prints
// one line per detection.
#include <cstdio>
#include <filesystem>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>

#include "apps/command.h"
#include "core/kernels/parallel.h"
#include "data/image.h"
#include "data/labels.h"
#include "data/names.h"
#include "export/detector.h"
#include "export/draw_detections.h"
#include "export/predict.h"
#include "personalize/personalizer.h"
#include "util/run_dir.h"

namespace auxft::apps {
namespace {

namespace fs = std::filesystem;
namespace pz = personalize;

struct PersonalizeArgs {
  std::string model, store, image, box, name, labels, fine_names, features = "auxft", source, out = "runs/personal/exp";
  int coarse = -1, imgsz = 0, threads = 0;
  float conf = 0.25f, iou = 0.7f;
  bool use_coarse = false, exist_ok = false;
};

pz::PixelBox parse_box(const std::string& s) {
  std::vector<float> v;
  std::stringstream ss(s);
  for (std::string item; std::getline(ss, item, ',');) v.push_back(util::parse_float(item, "--box '" + s + "'"));
  if (v.size() != 4) throw std::invalid_argument("--box '" + s + "': expected x0,y0,x1,y1");
  return {v[0], v[1], v[2], v[3]};
}

struct NamedBox {
  pz::PixelBox box;
  std::string name;
};

// The boxes to enroll: each --labels box under its fine name, or --box/--name.
std::vector<NamedBox> boxes_to_enroll(const PersonalizeArgs& a, const cv::Mat& img) {
  if (a.labels.empty()) {
    if (a.box.empty() || a.name.empty()) throw std::invalid_argument("enroll: give --box and --name, or --labels");
    return {{parse_box(a.box), a.name}};
  }
  const std::vector<std::string> fine_names = a.fine_names.empty() ? std::vector<std::string>{}
                                                                   : data::read_names_yaml(a.fine_names);
  std::vector<NamedBox> out;
  data::LabelStats stats;
  const float W = static_cast<float>(img.cols), H = static_cast<float>(img.rows);
  for (const data::Box& b : data::read_label_file(a.labels, data::LabelOptions{}, stats))
    out.push_back({{(b.cx - b.w / 2) * W, (b.cy - b.h / 2) * H, (b.cx + b.w / 2) * W, (b.cy + b.h / 2) * H},
                   b.cls < static_cast<int>(fine_names.size()) ? fine_names[b.cls] : "instance" + std::to_string(b.cls)});
  return out;
}

void run_enroll(const PersonalizeArgs& a) {
  if (a.threads > 0) set_num_threads(a.threads);
  const std::unique_ptr<exporting::Detector> model = exporting::load_detector(a.model);
  const cv::Mat img = data::read_image(a.image);
  const std::vector<NamedBox> boxes = boxes_to_enroll(a, img);
  const std::optional<int> coarse = a.coarse >= 0 ? std::optional<int>(a.coarse) : std::nullopt;
  auto report = [&](const pz::StoreInstance& s) {
    std::printf("enrolled '%s' (fine %d, coarse %d %s), %lld vector(s)\n", s.name.c_str(), s.fine, s.coarse,
                s.coarse_name.c_str(), static_cast<long long>(s.count));
  };
  // Load, enroll and save under the store's lock, so that concurrent enroll
  // runs on one store each keep their vectors.
  const pz::PrototypeStore store = pz::update_store(a.store, [&](pz::PrototypeStore& s) {
    pz::FeatureOptions fo;
    fo.kind = pz::parse_feature_kind(s.instances.empty() ? a.features : s.features);
    pz::Personalizer p(*model, fo, s, a.imgsz);
    const exporting::NetworkInput in = exporting::prepare_input(img, p.input_options());
    for (const NamedBox& b : boxes) report(p.enroll(in, b.box, b.name, coarse));
  });
  std::printf("%s: %zu instance(s), %s features, dim %lld\n", a.store.c_str(), store.instances.size(),
              store.features.c_str(), static_cast<long long>(store.dim));
}

void run_personal_detect(const PersonalizeArgs& a) {
  if (a.threads > 0) set_num_threads(a.threads);
  const std::unique_ptr<exporting::Detector> model = exporting::load_detector(a.model);
  pz::PrototypeStore store = pz::PrototypeStore::load(a.store);
  pz::FeatureOptions fo;
  fo.kind = pz::parse_feature_kind(store.features);
  fo.pool = pz::parse_pool_mode(store.pool);
  pz::Personalizer p(*model, fo, store, a.imgsz);
  const auto files = exporting::list_sources(a.source);
  const fs::path out = util::increment_run_dir(a.out, a.exist_ok);
  fs::create_directories(out);
  // Personal names after the coarse names: class id nc + fine.
  const std::vector<std::string>& coarse_names = model->names();
  std::vector<std::string> names = coarse_names;
  for (const auto& s : store.instances) {
    if (names.size() <= coarse_names.size() + s.fine) names.resize(coarse_names.size() + s.fine + 1);
    names[coarse_names.size() + s.fine] = s.name;
  }
  std::vector<std::string> skipped;
  for (const fs::path& f : files) {
    // One bad image (unreadable, degenerate size) is reported by name and skipped, as `auxft detect` does.
    try {
      // The predict pipeline with the AuXFT letterbox (export/predict.h), personal labels on top.
      cv::Mat img = data::read_image(f.string());
      const auto dets = p.detect(exporting::prepare_input(img, p.input_options()), a.conf, a.iou, a.use_coarse);
      std::vector<nn::Detection> draw;
      std::string line = f.filename().string() + ":";
      for (const auto& d : dets) {
        nn::Detection x = d.det;
        if (d.fine != pz::kNoFine) x.cls = static_cast<int>(coarse_names.size()) + d.fine;
        draw.push_back(x);
        char conf[32];
        std::snprintf(conf, sizeof conf, " %.2f;", static_cast<double>(d.det.conf));
        line.append(" ").append(d.label).append(conf);
      }
      std::printf("%s%s\n", line.c_str(), dets.empty() ? " nothing" : "");
      exporting::draw_detections(img, draw, names);
      data::write_image_atomic(out / f.filename(), img);
    } catch (const std::exception& e) {
      std::fprintf(stderr, "personalize detect: %s: skipped: %s\n", f.string().c_str(), e.what());
      skipped.push_back(f.string());
    }
  }
  std::printf("Results saved to %s\n", out.string().c_str());
  if (!skipped.empty()) {
    std::fprintf(stderr, "personalize detect: %zu of %zu images skipped\n", skipped.size(), files.size());
    if (skipped.size() == files.size()) throw std::runtime_error("personalize detect: no image could be processed");
  }
}

void common(CLI::App* cmd, PersonalizeArgs& a) {
  cmd->add_option("--model", a.model, "AuXFT checkpoint (.safetensors)")->required()->check(CLI::ExistingFile);
  cmd->add_option("--store", a.store, "prototype store (JSON)")->required();
  cmd->add_option("--imgsz", a.imgsz, "network input (default: the checkpoint's imgsz)");
  cmd->add_option("--threads", a.threads, "CPU threads (default: all)")->check(ThreadCount);
}

void setup_personalize(CLI::App& root) {
  CLI::App* pers = root.add_subcommand("personalize", "personal instances: enroll from a few boxes, then detect them");
  pers->require_subcommand(1);
  auto a = std::make_shared<PersonalizeArgs>();
  CLI::App* enroll = pers->add_subcommand("enroll", "add an instance (or more vectors of one) to the store");
  common(enroll, *a);
  enroll->add_option("--image", a->image, "image showing the instance")->required()->check(CLI::ExistingFile);
  enroll->add_option("--box", a->box, "x0,y0,x1,y1 in image pixels");
  enroll->add_option("--name", a->name, "instance name, e.g. \"my mug\"");
  enroll->add_option("--labels", a->labels, "YOLO label file with fine ids (instead of --box/--name)")
      ->check(CLI::ExistingFile);
  enroll->add_option("--fine-names", a->fine_names, "yaml with the fine names for --labels")->check(CLI::ExistingFile);
  enroll->add_option("--coarse", a->coarse, "coarse class id (default: the detector's prediction for the box)");
  enroll->add_option("--features", a->features, "auxft | last | concat (a new store only)")->capture_default_str();
  enroll->callback([a] { run_enroll(*a); });

  CLI::App* det = pers->add_subcommand("detect", "detect with personal labels");
  common(det, *a);
  det->add_option("--source", a->source, "image or folder")->required();
  det->add_option("--out", a->out, "output folder (exp, exp2, ...)")->capture_default_str();
  det->add_option("--conf", a->conf, "confidence threshold")->capture_default_str();
  det->add_option("--iou", a->iou, "NMS IoU threshold")->capture_default_str();
  det->add_flag("--coarse", a->use_coarse, "keep the coarse fallback: unsure detections keep their coarse name");
  det->add_flag("--exist-ok", a->exist_ok, "write into --out even if it exists");
  det->callback([a] { run_personal_detect(*a); });
}

}  // namespace

AUXFT_REGISTER_COMMAND(personalize, setup_personalize);

}  // namespace auxft::apps
