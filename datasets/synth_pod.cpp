// The POD-layout personalization part of `auxft data synth` (datasets/synth.h).
#include <nlohmann/json.hpp>

#include <algorithm>

#include "data/files.h"
#include "data/labels.h"
#include "datasets/synth_objects.h"
#include "datasets/synth_scene.h"
#include "datasets/synth_util.h"
#include "util/atomic_file.h"

namespace auxft::datasets::synth {

using data::DataError;
using data::format_label_line;
namespace fs = std::filesystem;

namespace {

constexpr int kPersonal = kPersonalPerClass;  // personal instances per coarse class (POD)
constexpr int kTrainPerInstance = 5;          // training images per instance
const char* const kSceneKinds[3] = {"alone", "same", "other"};

std::string fine_name(int fine) {
  return synth_classes()[static_cast<size_t>(fine / kPersonal)].key + std::to_string(fine % kPersonal + 1);
}

ObjectRequest personal(int fine) {
  ObjectRequest r;
  r.cls = fine / kPersonal;
  r.instance = kPersonalBase + fine % kPersonal;
  r.fine = fine;
  return r;
}

// YOLO label text of the objects inside `crop` (the whole image when crop is
// the frame); an object must have >= half its box inside to count.
std::string labels_in(const std::vector<PlacedObject>& objs, const cv::Rect2d& crop) {
  std::string text;
  for (const auto& p : objs) {
    if (p.depiction || p.req.fine < 0) continue;
    const cv::Rect2d in = p.box & crop;
    if (in.area() < 0.5 * p.box.area() || in.area() <= 0) continue;
    text += format_label_line(p.req.fine, (in.x - crop.x + in.width / 2) / crop.width,
                              (in.y - crop.y + in.height / 2) / crop.height, in.width / crop.width,
                              in.height / crop.height);
  }
  return text;
}

// An image (JPEG bytes) and its labels into each of the given folders.
void write_sample(const std::vector<std::string>& dirs, const std::string& stem, const std::string& jpeg,
                  const std::string& labels, std::atomic<int64_t>& written) {
  for (const auto& dir : dirs) {
    write_bytes(dir + "/images/" + stem + ".jpg", jpeg, written);
    write_bytes(dir + "/labels/" + stem + ".txt", labels, written);
  }
}

// A square crop around the target, about 2.2x its size, inside the frame.
cv::Rect crop_around(const cv::Rect2d& box, cv::Size size) {
  const int side = std::clamp(static_cast<int>(2.2 * std::max(box.width, box.height)), 96,
                              std::min(size.width, size.height));
  int x = static_cast<int>(box.x + box.width / 2 - side / 2.0), y = static_cast<int>(box.y + box.height / 2 - side / 2.0);
  x = std::clamp(x, 0, size.width - side);
  y = std::clamp(y, 0, size.height - side);
  return cv::Rect(x, y, side, side);
}

}  // namespace

void generate_pod(const SynthOptions& opt, const ScaleConfig& sc, const ClassRemap& remap, const std::string& dir,
                  int threads, std::atomic<int64_t>& written, SynthReport& report) {
  const int n_fine = kNumCoarse * kPersonal;
  for (const char* sub : {"train", "val", "val_light", "val_dark", "val_crop", "val_crop_light", "val_crop_dark"}) {
    fs::create_directories(fs::path(dir) / sub / "images");
    fs::create_directories(fs::path(dir) / sub / "labels");
  }

  // Training: the instance alone, 5 poses/scales, ordinary light.
  parallel_items(n_fine * kTrainPerInstance, threads, [&](int64_t item) {
    const int fine = static_cast<int>(item / kTrainPerInstance), k = static_cast<int>(item % kTrainPerInstance);
    for (uint64_t attempt = 0;; ++attempt) {
      Generator g(mix_seed(mix_seed(opt.seed, 0x90D7ull), static_cast<uint64_t>(item) * 64 + attempt));
      const auto [w, h] = sc.sizes[g.randint(sc.sizes.size())];
      SceneSpec spec;
      spec.width = w, spec.height = h;
      spec.world = sc.world;
      spec.objects = {personal(fine)};
      spec.min_size = sc.support_min, spec.max_size = sc.support_max, spec.max_outside = 0.05, spec.occluders_max = 0;
      spec.max_rotation_deg = sc.pod_rotation_deg;
      Scene scene = compose_scene(spec, opt.seed, g);
      if (scene.objects.empty()) {  // could not place it: another layout
        if (attempt > 100) throw DataError("synth: cannot place a training object");
        continue;
      }
      apply_lighting(scene.image, Lighting::kNormal, g);
      write_sample({dir + "/train"}, fine_name(fine) + "_" + std::to_string(k), encode_jpeg(scene.image),
                   labels_in(scene.objects, cv::Rect2d(0, 0, w, h)), written);
      break;
    }
  });

  // Validation: 3 scenes per instance, each in light and dark with the same
  // layout, plus crops around the instance.
  parallel_items(n_fine * 3, threads, [&](int64_t item) {
    const int fine = static_cast<int>(item / 3), kind = static_cast<int>(item % 3);
    const int cls = fine / kPersonal;
    for (uint64_t attempt = 0;; ++attempt) {
      Generator g(mix_seed(mix_seed(opt.seed, 0x9A1ull), static_cast<uint64_t>(item) * 64 + attempt));
      const auto [w, h] = sc.sizes[g.randint(sc.sizes.size())];
      SceneSpec spec;
      spec.world = sc.world;
      spec.width = w, spec.height = h;
      spec.objects = {personal(fine)};
      if (kind == 1) {
        for (int j = 0; j < kPersonal; ++j)
          if (cls * kPersonal + j != fine) spec.objects.push_back(personal(cls * kPersonal + j));
      } else if (kind == 2) {
        int other1 = static_cast<int>(g.randint(kNumCoarse - 1));
        if (other1 >= cls) ++other1;
        int other2 = static_cast<int>(g.randint(kNumCoarse - 2));
        for (int c : {std::min(cls, other1), std::max(cls, other1)})
          if (other2 >= c) ++other2;
        for (int c : {other1, other2}) spec.objects.push_back(personal(c * kPersonal + static_cast<int>(g.randint(kPersonal))));
      }
      spec.min_size = sc.val_min, spec.max_size = sc.val_max, spec.max_outside = 0.0, spec.max_covered = 0.3;
      spec.max_rotation_deg = sc.pod_rotation_deg;
      const Scene scene = compose_scene(spec, opt.seed, g);
      const auto target = std::find_if(scene.objects.begin(), scene.objects.end(),
                                       [&](const PlacedObject& p) { return p.req.fine == fine; });
      if (target == scene.objects.end() || scene.objects.size() < spec.objects.size()) {
        if (attempt > 100) throw DataError("synth: cannot place a validation scene");
        continue;
      }
      const std::string full_labels = labels_in(scene.objects, cv::Rect2d(0, 0, w, h));
      const cv::Rect crop = crop_around(target->box, scene.image.size());
      const std::string crop_labels = labels_in(scene.objects, cv::Rect2d(crop));
      for (const Lighting light : {Lighting::kLight, Lighting::kDark}) {
        const char* lname = light == Lighting::kLight ? "light" : "dark";
        Generator gl(mix_seed(mix_seed(opt.seed, 0x119Bull), static_cast<uint64_t>(item) * 2 + (light == Lighting::kDark)));
        cv::Mat img = scene.image.clone();
        apply_lighting(img, light, gl);
        const std::string stem = fine_name(fine) + "_" + kSceneKinds[kind] + "_" + lname;
        // val holds both lightings, val_crop both crops (POD's val_mode 0 and 3).
        write_sample({dir + "/val_" + lname, dir + "/val"}, stem, encode_jpeg(img), full_labels, written);
        write_sample({dir + "/val_crop_" + std::string(lname), dir + "/val_crop"}, stem,
                     encode_jpeg(img(crop).clone()), crop_labels, written);
      }
      break;
    }
  });
  report.pod_train_images = n_fine * kTrainPerInstance;
  report.pod_val_images = n_fine * 3 * 2;

  // class_to_images.json: fine class -> its training images (stems), the file
  // the POD episodes sample support shots from.
  nlohmann::ordered_json c2i;
  for (int f = 0; f < n_fine; ++f) {
    std::vector<std::string> stems;
    for (int k = 0; k < kTrainPerInstance; ++k) stems.push_back(fine_name(f) + "_" + std::to_string(k));
    c2i[fine_name(f)] = stems;
  }
  if (util::write_file_if_changed(dir + "/class_to_images.json", c2i.dump(2) + "\n")) ++written;

  std::string y = "# POD-layout personalization set written by `auxft data synth` (seed " + std::to_string(opt.seed) +
                  ")\n# val folders: val, val_light, val_dark, val_crop, val_crop_light, val_crop_dark\n";
  y += "path: " + fs::absolute(dir).lexically_normal().string() + "\ntrain: train/images\nval: val_crop/images\n";
  y += "names:\n";
  for (int f = 0; f < n_fine; ++f) y += "  " + std::to_string(f) + ": " + fine_name(f) + "\n";
  y += "coarse_names:\n";
  for (int c = 0; c < remap.num_classes(); ++c) y += "  " + std::to_string(c) + ": " + remap.names()[static_cast<size_t>(c)] + "\n";
  y += "fine_names:\n";
  for (int f = 0; f < n_fine; ++f) y += "  " + std::to_string(f) + ": " + fine_name(f) + "\n";
  y += "idmap:\n";
  for (int f = 0; f < n_fine; ++f) y += "  " + std::to_string(f) + ": " + std::to_string(target_id_of(remap, f / kPersonal)) + "\n";
  if (util::write_file_if_changed(dir + "/data.yaml", y)) ++written;
}

}  // namespace auxft::datasets::synth
