// auxft personalize: enroll personal instances and detect them, no retraining.
//
//   auxft personalize enroll --model M --store PROTOS.json --image IMG
//                            [--box x0,y0,x1,y1] --name "my mug" [--coarse mug|3]
//                            | --labels IMG.txt --fine-names data.yaml [--coarse ...]
//                            [--features auxft|last|concat]
//   auxft personalize detect --model M --store PROTOS.json --source SRC [--out DIR]
//                            [--conf 0.25] [--iou 0.7] [--coarse] [--classes 0 2]
//                            [--save-txt] [--save-crop] [--line-width N]
//   auxft personalize list   --store PROTOS.json
//   auxft personalize remove --store PROTOS.json --name NAME
//   auxft personalize rename --store PROTOS.json --name OLD --to NEW
//
// Enrolment boxes, names and coarse classes: personalize/enroll_boxes.h (no
// default name; without --box the whole image is the box). The store is
// rewritten atomically under a lock on "<store>.lock" held from the read to
// the write (personalize/store.h: concurrent runs lose nothing); list reads
// it, remove / rename rewrite it the same way. detect reads --source as
// `auxft detect` does (export/predict_source.h) and draws a personal match as
// "my mug 0.83" (the match score), a coarse-fallback detection of a class with
// enrolled instances as "cup 0.61 (coarse)" (the detector's confidence), any
// other detection as detect draws it ("cat 0.53").
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "apps/cli_limits.h"
#include "apps/command.h"
#include "core/kernels/parallel.h"
#include "data/image.h"
#include "export/detector.h"
#include "export/draw_detections.h"
#include "export/predict.h"
#include "export/predict_source.h"
#include "personalize/enroll_boxes.h"
#include "personalize/personalizer.h"
#include "util/atomic_file.h"
#include "util/printable.h"
#include "util/run_dir.h"

namespace auxft::apps {
namespace {

namespace fs = std::filesystem;
namespace pz = personalize;

struct PersonalizeArgs {
  std::string model, store, image, features = "auxft", source, out = "runs/personal/exp", to;
  pz::EnrolOptions enrol;
  std::vector<int> classes;
  int imgsz = 0, threads = 0, line_width = 0;
  float conf = 0.25f, iou = 0.7f;
  bool use_coarse = false, exist_ok = false, save_txt = false, save_crop = false;
};

void run_enroll(const PersonalizeArgs& a) {
  if (a.threads > 0) set_num_threads(a.threads);
  const std::unique_ptr<exporting::Detector> model = exporting::load_detector(a.model);
  const cv::Mat img = data::read_image(a.image);
  const std::vector<pz::EnrolBox> boxes = pz::enrol_boxes(a.enrol, img.cols, img.rows, model->names());
  // Load, enroll and save under the store's lock, so that concurrent enroll
  // runs on one store each keep their vectors.
  const pz::PrototypeStore store = pz::update_store(a.store, [&](pz::PrototypeStore& s) {
    pz::FeatureOptions fo;
    fo.kind = pz::parse_feature_kind(s.instances.empty() ? a.features : s.features);
    pz::Personalizer p(*model, fo, s, a.imgsz);
    const exporting::NetworkInput in = exporting::prepare_input(img, p.input_options());
    for (const pz::EnrolBox& b : boxes) {
      const pz::StoreInstance& s = p.enroll(in, b.box, b.name, b.coarse);
      const std::string from = b.coarse_from.empty() ? "the detector's class for the box" : b.coarse_from;
      std::printf("enrolled '%s' (fine %d, coarse %d %s from %s), %lld vector(s)\n", s.name.c_str(), s.fine, s.coarse,
                  s.coarse_name.c_str(), from.c_str(), static_cast<long long>(s.count));
    }
  });
  std::printf("%s: %zu instance(s), %s features, dim %lld\n", a.store.c_str(), store.instances.size(),
              store.features.c_str(), static_cast<long long>(store.dim));
}

void run_list(const PersonalizeArgs& a) {
  const pz::PrototypeStore s = pz::PrototypeStore::load(a.store);
  std::printf("%s: %zu instance(s), %s features, dim %lld\n", a.store.c_str(), s.instances.size(), s.features.c_str(),
              static_cast<long long>(s.dim));
  size_t wn = 4, wc = 6;
  for (const auto& i : s.instances) {
    wn = std::max(wn, i.name.size());
    wc = std::max(wc, std::to_string(i.coarse).size() + 1 + i.coarse_name.size());
  }
  std::printf("  %-*s  %-*s  %5s  %s\n", static_cast<int>(wn), "name", static_cast<int>(wc), "coarse", "shots", "enrolled");
  for (const auto& i : s.instances) {
    const std::string coarse = std::to_string(i.coarse) + " " + i.coarse_name;
    std::printf("  %-*s  %-*s  %5lld  %s\n", static_cast<int>(wn), i.name.c_str(), static_cast<int>(wc), coarse.c_str(),
                static_cast<long long>(i.count), i.enrolled.empty() ? "-" : i.enrolled.c_str());
  }
}

// remove / rename: the store must exist; rewritten atomically under its lock.
void edit_store(const PersonalizeArgs& a, const std::function<void(pz::PrototypeStore&)>& edit, const std::string& done) {
  if (!fs::is_regular_file(a.store)) throw pz::StoreError(a.store + ": no such prototype store");
  const pz::PrototypeStore s = pz::update_store(a.store, edit);
  std::printf("%s: %s; %zu instance(s) left\n", a.store.c_str(), done.c_str(), s.instances.size());
}

// The drawn label (see the header comment) and the --save-txt row of one detection.
std::string draw_label(const pz::PersonalDetection& d, const std::vector<std::string>& coarse_names) {
  char v[32];
  std::snprintf(v, sizeof v, " %.2f", static_cast<double>(d.personal() ? d.score : d.det.conf));
  if (d.personal()) return d.label + v;
  return exporting::detection_label(d.det, coarse_names) + (d.fallback ? " (coarse)" : "");
}

std::string txt_row(const pz::PersonalDetection& d, const cv::Mat& img) {
  char tail[64];
  std::snprintf(tail, sizeof tail, " %s %d %.4f ", d.personal() ? "personal" : "coarse", d.fine,
                static_cast<double>(d.score));
  return nn::yolo_txt_line(d.det, img.rows, img.cols) + tail + d.label + "\n";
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
  const std::vector<std::string>& coarse_names = model->names();
  const int nc = static_cast<int>(coarse_names.size());
  nn::NmsOptions nms;
  nms.conf = a.conf;
  nms.iou = a.iou;
  nms.classes = a.classes;
  exporting::AnnotatedOutput pictures(out);
  std::vector<std::string> skipped;
  auto skip = [&](const fs::path& f, const std::string& why) {
    std::fprintf(stderr, "personalize detect: %s: skipped: %s\n", f.string().c_str(), why.c_str());
    skipped.push_back(f.string());
  };
  int done = 0;
  exporting::for_each_frame(
      files,
      [&](const exporting::SourceFrame& f, size_t) {
        // One bad image (degenerate size) is reported by name and skipped, as `auxft detect` does.
        std::vector<pz::PersonalDetection> dets;
        try {
          // The predict pipeline with the AuXFT letterbox (export/predict.h), personal labels on top.
          dets = p.detect(exporting::prepare_input(f.image, p.input_options()), nms, a.use_coarse);
        } catch (const std::exception& e) {
          skip(f.path, e.what());
          return;
        }
        std::vector<exporting::LabeledBox> draw;
        std::string line = (f.is_video() ? f.stem() : f.path.filename().string()) + ":", txt;
        for (const auto& d : dets) {
          exporting::LabeledBox b{d.det, draw_label(d, coarse_names)};
          if (d.personal()) b.det.cls = nc + d.fine;  // a colour of its own per instance
          draw.push_back(b);
          line.append(" ").append(b.label).append(d.personal() ? " (match);" : ";");
          txt += txt_row(d, f.image);
          if (a.save_crop) exporting::save_crop(out, d.label, f.stem(), f.image, d.det);
        }
        // Coarse names come from the model: a control byte is printed as \xNN (issue 15).
        std::printf("%s%s\n", util::printable(line).c_str(), dets.empty() ? " nothing" : "");
        if (a.save_txt) util::write_file_atomic(out / "labels" / (f.stem() + ".txt"), txt);
        cv::Mat annotated = f.image.clone();
        exporting::draw_labeled_boxes(annotated, draw, a.line_width);
        pictures.write(f, annotated);
        ++done;
      },
      skip);
  pictures.close();
  std::printf("Results saved to %s\n", out.string().c_str());
  if (!skipped.empty()) {
    std::fprintf(stderr, "personalize detect: %zu of %zu images skipped\n", skipped.size(), files.size());
    if (done == 0) throw std::runtime_error("personalize detect: no image could be processed");
  }
}

void common(CLI::App* cmd, PersonalizeArgs& a) {
  cmd->add_option("--model", a.model, "AuXFT checkpoint (.safetensors)")->required()->check(CLI::ExistingFile);
  cmd->add_option("--store", a.store, "prototype store (JSON)")->required();
  cmd->add_option("--imgsz", a.imgsz, "network input, 32..4096, rounded up to a multiple of 32 (default: the checkpoint's imgsz)")
      ->transform(StrideImageSize());
  cmd->add_option("--threads", a.threads, "CPU threads (default: all)")->check(ThreadCount);
}

void setup_enroll(CLI::App* pers, const std::shared_ptr<PersonalizeArgs>& a) {
  CLI::App* enroll = pers->add_subcommand("enroll", "add an instance (or more vectors of one) to the store");
  common(enroll, *a);
  enroll->add_option("--image", a->image, "image showing the instance (a crop of it without --box/--labels)")
      ->required()
      ->check(CLI::ExistingFile);
  enroll->add_option("--box", a->enrol.box, "x0,y0,x1,y1 in image pixels (default: the whole image)");
  enroll->add_option("--name", a->enrol.name, "instance name, e.g. \"my mug\" (required without --fine-names)");
  enroll->add_option("--labels", a->enrol.labels, "YOLO label file with fine ids (instead of --box)")
      ->check(CLI::ExistingFile);
  enroll->add_option("--fine-names", a->enrol.fine_names,
                     "data.yaml naming the --labels ids (fine_names: or names:); its idmap and coarse_names give "
                     "the coarse class")
      ->check(CLI::ExistingFile);
  enroll->add_option("--coarse", a->enrol.coarse,
                     "coarse class, by name (mug) or id (default: the yaml's idmap, else the detector's class)");
  enroll->add_option("--features", a->features, "auxft | last | concat (a new store only)")->capture_default_str();
  enroll->callback([a] { run_enroll(*a); });
}

void setup_detect(CLI::App* pers, const std::shared_ptr<PersonalizeArgs>& a) {
  CLI::App* det = pers->add_subcommand("detect", "detect with personal labels");
  common(det, *a);
  det->add_option("--source", a->source, "image, video, folder, quoted glob ('imgs/*.jpg') or .txt list")->required();
  det->add_option("--out", a->out, "output folder (exp, exp2, ...)")->capture_default_str();
  det->add_option("--conf", a->conf, "confidence threshold, 0..1")->capture_default_str()->check(RealRange(0, 1));
  det->add_option("--iou", a->iou, "NMS IoU threshold, 0..1")->capture_default_str()->check(RealRange(0, 1));
  det->add_option("--classes", a->classes, "keep only these coarse class ids (e.g. --classes 0 2)")
      ->check(IntRange(0, kMaxClassId));
  det->add_flag("--coarse", a->use_coarse, "keep the coarse fallback: unsure detections keep their coarse name");
  det->add_flag("--save-txt", a->save_txt,
                "write labels/<stem>.txt: class cx cy w h conf kind fine score name (docs/personalize.md)");
  det->add_flag("--save-crop", a->save_crop, "save each box to crops/<name>/<stem>.jpg");
  det->add_option("--line-width", a->line_width, "box line width in pixels (default: from the image size)")
      ->check(IntRange(1, kMaxLineWidth));
  det->add_flag("--exist-ok", a->exist_ok, "write into --out even if it exists");
  det->callback([a] { run_personal_detect(*a); });
}

void setup_store_edits(CLI::App* pers, const std::shared_ptr<PersonalizeArgs>& a) {
  CLI::App* list = pers->add_subcommand("list", "list the store's instances (name, coarse class, shots, date)");
  list->add_option("--store", a->store, "prototype store (JSON)")->required()->check(CLI::ExistingFile);
  list->callback([a] { run_list(*a); });
  CLI::App* remove = pers->add_subcommand("remove", "remove an instance from the store");
  remove->add_option("--store", a->store, "prototype store (JSON)")->required();
  remove->add_option("--name", a->enrol.name, "the instance to remove")->required();
  remove->callback([a] {
    edit_store(*a, [&](pz::PrototypeStore& s) { s.remove(a->enrol.name); }, "removed '" + a->enrol.name + "'");
  });
  CLI::App* rename = pers->add_subcommand("rename", "rename an instance of the store");
  rename->add_option("--store", a->store, "prototype store (JSON)")->required();
  rename->add_option("--name", a->enrol.name, "the instance's current name")->required();
  rename->add_option("--to", a->to, "its new name")->required();
  rename->callback([a] {
    edit_store(*a, [&](pz::PrototypeStore& s) { s.rename(a->enrol.name, a->to); },
               "renamed '" + a->enrol.name + "' to '" + a->to + "'");
  });
}

void setup_personalize(CLI::App& root) {
  CLI::App* pers = root.add_subcommand("personalize", "personal instances: enroll from a few boxes, then detect them");
  pers->require_subcommand(1);
  auto a = std::make_shared<PersonalizeArgs>();
  setup_enroll(pers, a);
  setup_detect(pers, a);
  setup_store_edits(pers, a);
}

}  // namespace

AUXFT_REGISTER_COMMAND(personalize, setup_personalize);

}  // namespace auxft::apps
