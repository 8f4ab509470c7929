#include "datasets/perseg_convert.h"

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cstdio>
#include <stdexcept>

#include "data/image_header.h"

namespace auxft::datasets {

using data::data_error;

namespace {

struct PerSegImage {
  fs::path image;
  std::string out_stem;  // <object>_<NN>
  std::string row;       // its label line
};

// The output image's file name, the one the episode files list.
std::string out_name(const PerSegImage& im) { return im.out_stem + im.image.extension().string(); }

struct PerSegObject {
  std::string name;
  int fine = 0;
  std::vector<PerSegImage> images;  // name order
};

// RAW itself, or RAW/PerSeg when the zip was extracted with its top folder.
fs::path find_raw_root(const fs::path& src) {
  std::error_code ec;
  if (fs::is_directory(src / "Images", ec)) return src;
  if (fs::is_directory(src / "PerSeg" / "Images", ec)) return src / "PerSeg";
  data_error((src / "Images").string(), 0,
             "no PerSeg Images folder here (expected --src to hold Images/<object>/ and Annotations/<object>/, or "
             "PerSeg/ with them)");
}

std::vector<std::string> object_folders(const fs::path& images_dir) {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(images_dir))
    if (e.is_directory()) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

// The tight box of the mask's foreground (any channel != 0) as a YOLO row.
std::string mask_row(const fs::path& mask_path, const fs::path& image_path, int fine) {
  data::check_image_pixels(image_path.string());  // before the decoder allocates (data/image_header.h)
  data::check_image_pixels(mask_path.string());
  const cv::Mat image = cv::imread(image_path.string(), cv::IMREAD_COLOR);
  if (image.empty()) data_error(image_path.string(), 0, "cannot read the image");
  const cv::Mat mask = cv::imread(mask_path.string(), cv::IMREAD_COLOR);
  if (mask.empty()) data_error(mask_path.string(), 0, "cannot read the mask");
  if (mask.size() != image.size())
    data_error(mask_path.string(), 0,
               "mask is " + std::to_string(mask.cols) + "x" + std::to_string(mask.rows) + " but its image " +
                   image_path.string() + " is " + std::to_string(image.cols) + "x" + std::to_string(image.rows));
  std::vector<cv::Mat> channels;
  cv::split(mask, channels);
  cv::Mat any = channels[0] | channels[1] | channels[2];
  std::vector<cv::Point> on;
  cv::findNonZero(any, on);
  if (on.empty()) data_error(mask_path.string(), 0, "the mask has no foreground pixels (all zero): no box for its image");
  const cv::Rect r = cv::boundingRect(on);  // covers the pixels: [x, x + width)
  return yolo_row(fine, r.x, r.y, r.x + r.width, r.y + r.height, image.cols, image.rows);
}

PerSegObject read_object(const fs::path& raw, const std::string& name, int fine, int max_images) {
  PerSegObject obj{name, fine, {}};
  const fs::path ann_dir = raw / "Annotations" / name;
  std::error_code ec;
  if (!fs::is_directory(ann_dir, ec))
    data_error(ann_dir.string(), 0, "the masks folder of object '" + name + "' is missing");
  std::vector<fs::path> images = data::list_images(raw / "Images" / name);
  if (max_images > 0 && images.size() > static_cast<size_t>(max_images)) images.resize(static_cast<size_t>(max_images));
  for (const auto& img : images) {
    const fs::path mask = ann_dir / (img.stem().string() + ".png");
    if (!fs::is_regular_file(mask, ec))
      data_error(mask.string(), 0, "the mask of " + img.string() + " is missing");
    obj.images.push_back({img, name + "_" + img.stem().string(), mask_row(mask, img, fine)});
  }
  return obj;
}

nlohmann::json inputs_json(const PerSegConvertOptions& opt, const fs::path& raw, const EvalMeta& meta) {
  return {{"src", fs::absolute(raw).lexically_normal().string()},
          {"meta_fnv1a64", meta.hash},
          {"episodes", opt.episodes},
          {"shots", opt.shots},
          {"seed", opt.seed},
          {"max_images", opt.max_images}};
}

std::string episodes_text(const std::vector<PerSegObject>& objects, const PerSegConvertOptions& opt) {
  std::vector<std::pair<std::vector<std::string>, std::vector<std::string>>> eps;
  for (int e = 0; e < opt.episodes; ++e) {
    std::vector<std::string> train, val;
    for (const auto& o : objects) {
      const EpisodeDraw d = draw_episode(opt.seed, opt.shots, e, o.fine, o.images.size(), 0);
      for (size_t i : d.support) train.push_back(out_name(o.images[i]));
      for (size_t i : d.query) val.push_back(out_name(o.images[i]));
    }
    eps.emplace_back(std::move(train), std::move(val));
  }
  return episodes_json(eps);
}

}  // namespace

PerSegConvertReport convert_perseg(const PerSegConvertOptions& opt) {
  if (opt.episodes < 1) throw std::invalid_argument("--episodes must be >= 1, got " + std::to_string(opt.episodes));
  if (opt.shots < 1) throw std::invalid_argument("--shots must be >= 1, got " + std::to_string(opt.shots));
  const fs::path raw = find_raw_root(opt.src);
  const EvalMeta meta = load_eval_meta(opt.meta, "perseg.yaml");

  PerSegConvertReport rep;
  rep.out = opt.out;
  std::vector<PerSegObject> objects;
  for (const auto& name : object_folders(raw / "Images")) {
    const auto it = std::find(meta.fine_names.begin(), meta.fine_names.end(), name);
    if (it == meta.fine_names.end()) {
      rep.skipped_objects.push_back(name);
      continue;
    }
    const int fine = static_cast<int>(it - meta.fine_names.begin());
    if (!opt.quiet) std::fprintf(stderr, "perseg: reading %s (fine id %d)\n", name.c_str(), fine);
    objects.push_back(read_object(raw, name, fine, opt.max_images));
    const PerSegObject& o = objects.back();
    if (o.images.size() <= static_cast<size_t>(opt.shots))
      data_error((raw / "Images" / name).string(), 0,
                 "object '" + name + "' has " + std::to_string(o.images.size()) + " images; " +
                     std::to_string(opt.shots) + " support shots need at least " + std::to_string(opt.shots + 1));
  }
  if (objects.empty())
    data_error((raw / "Images").string(), 0, "no object folder here is listed in the meta's fine_names (" + meta.file + ")");
  std::sort(objects.begin(), objects.end(), [](const auto& a, const auto& b) { return a.fine < b.fine; });

  ConvertPlan plan;
  for (const auto& o : objects)
    for (const auto& im : o.images) {
      plan.images.push_back({im.image, "images/" + out_name(im)});
      plan.texts.emplace_back("labels/" + im.out_stem + ".txt", im.row);
      ++rep.images;
    }
  plan.texts.emplace_back("episodes.json", episodes_text(objects, opt));
  plan.texts.emplace_back("data.yaml", eval_meta_yaml(meta,
                                                      "PerSeg written by `auxft data perseg` from " + raw.string() +
                                                          "\nclass names and idmap from " + meta.file,
                                                      "images"));
  rep.objects = static_cast<int>(objects.size());
  rep.write = write_plan(opt.out, "perseg", inputs_json(opt, raw, meta), opt.replace, plan, opt.place, opt.quiet);
  return rep;
}

std::string format_report(const PerSegConvertReport& r) {
  std::string s = "PerSeg: " + std::to_string(r.objects) + " objects, " + std::to_string(r.images) + " images -> " +
                  r.out + " (" + r.write.output_state + "; " + std::to_string(r.write.files_written) + " files written, " +
                  std::to_string(r.write.files_removed) + " removed)\n";
  if (!r.skipped_objects.empty()) {
    s += "skipped (not in the meta's fine_names; give --meta with them to include):";
    for (const auto& n : r.skipped_objects) s += " " + n;
    s += "\n";
  }
  s += "evaluate with: auxft eval fewshot --dataset perseg --root " + r.out + " ...\n";
  return s;
}

}  // namespace auxft::datasets
