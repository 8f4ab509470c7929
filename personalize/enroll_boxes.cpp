// The boxes of `personalize enroll` (see enroll_boxes.h).
#include "personalize/enroll_boxes.h"

#include <algorithm>
#include <sstream>
#include <stdexcept>

#include "data/labels.h"
#include "data/yolo_dataset.h"
#include "util/parse.h"

namespace auxft::personalize {
namespace {

std::string class_list(const std::vector<std::string>& names) {
  std::string s;
  for (size_t i = 0; i < names.size(); ++i) s += (i ? ", " : "") + std::to_string(i) + " " + names[i];
  return s;
}

// True when the model carries no real class names (none, or only "class<i>").
bool unnamed(const std::vector<std::string>& names) {
  for (size_t i = 0; i < names.size(); ++i)
    if (names[i] != "class" + std::to_string(i)) return false;
  return true;
}

// The model's class for the yaml's coarse id c: by name through coarse_names
// (the yaml's ids need not be the model's), by id when either side has no names.
int model_class_for(const data::DataYaml& y, int c, const std::string& who, const std::vector<std::string>& model_names) {
  if (y.coarse_names.empty() || unnamed(model_names)) return c;
  const std::string& cname = y.coarse_names.at(static_cast<size_t>(c));
  const auto it = std::find(model_names.begin(), model_names.end(), cname);
  if (it == model_names.end())
    throw std::invalid_argument(y.file + ": " + who + " maps to coarse class " + std::to_string(c) + " '" + cname +
                                "', which is not a class of the model (" + class_list(model_names) +
                                "); pass --coarse");
  return static_cast<int>(it - model_names.begin());
}

std::vector<EnrolBox> label_boxes(const EnrolOptions& o, int W, int H, const std::vector<std::string>& model_names) {
  if (!o.box.empty()) throw std::invalid_argument("enroll: give --box or --labels, not both");
  if (o.fine_names.empty() && o.name.empty())
    throw std::invalid_argument("enroll: " + o.labels +
                                " holds fine class ids; pass --fine-names data.yaml for their names, or --name");
  data::LabelStats stats;
  const std::vector<data::Box> boxes = data::read_label_file(o.labels, data::LabelOptions{}, stats);
  if (boxes.empty()) throw std::invalid_argument("enroll: " + o.labels + ": no boxes (missing or empty label file)");
  std::optional<data::DataYaml> yaml;
  if (!o.fine_names.empty()) yaml = data::DataYaml::load(o.fine_names);
  if (!o.name.empty() && std::any_of(boxes.begin(), boxes.end(), [&](const data::Box& b) { return b.cls != boxes[0].cls; }))
    throw std::invalid_argument("enroll: --name '" + o.name + "' for " + o.labels +
                                ", which holds several class ids; use --fine-names");
  const std::vector<int> idmap = yaml ? yaml->idmap_vector() : std::vector<int>{};
  const size_t n_fine = yaml ? yaml->fine_class_count() : 0;
  std::vector<EnrolBox> out;
  for (const data::Box& b : boxes) {
    EnrolBox e;
    e.box = {(b.cx - b.w / 2) * W, (b.cy - b.h / 2) * H, (b.cx + b.w / 2) * W, (b.cy + b.h / 2) * H};
    if (!o.name.empty()) {
      e.name = o.name;
    } else {
      if (b.cls < 0 || static_cast<size_t>(b.cls) >= n_fine)
        throw std::invalid_argument(o.labels + ": class id " + std::to_string(b.cls) + " has no name in " +
                                    o.fine_names + " (" + std::to_string(n_fine) + " fine names)");
      e.name = (yaml->fine_names.empty() ? yaml->names : yaml->fine_names)[static_cast<size_t>(b.cls)];
    }
    if (yaml && b.cls >= 0 && static_cast<size_t>(b.cls) < idmap.size() && idmap[static_cast<size_t>(b.cls)] >= 0) {
      e.coarse = model_class_for(*yaml, idmap[static_cast<size_t>(b.cls)], "fine class " + std::to_string(b.cls) + " '" + e.name + "'",
                                 model_names);
      e.coarse_from = o.fine_names;
    }
    out.push_back(std::move(e));
  }
  return out;
}

}  // namespace

PixelBox parse_box(const std::string& s) {
  std::vector<float> v;
  std::stringstream ss(s);
  for (std::string item; std::getline(ss, item, ',');) v.push_back(util::parse_float(item, "--box '" + s + "'"));
  if (v.size() != 4) throw std::invalid_argument("--box '" + s + "': expected x0,y0,x1,y1");
  return {v[0], v[1], v[2], v[3]};
}

int parse_coarse(const std::string& value, const std::vector<std::string>& names) {
  const auto it = std::find(names.begin(), names.end(), value);
  if (it != names.end()) return static_cast<int>(it - names.begin());
  const bool digits = !value.empty() && std::all_of(value.begin(), value.end(), [](unsigned char c) { return std::isdigit(c); });
  if (digits && value.size() < 10 && std::stoi(value) < static_cast<int>(names.size())) return std::stoi(value);
  throw std::invalid_argument("--coarse '" + value + "': not a class of the model (" + class_list(names) + ")");
}

std::vector<EnrolBox> enrol_boxes(const EnrolOptions& o, int W, int H, const std::vector<std::string>& model_names) {
  std::vector<EnrolBox> out;
  if (!o.labels.empty()) {
    out = label_boxes(o, W, H, model_names);
  } else {
    if (o.name.empty())
      throw std::invalid_argument(
          "enroll: name the instance with --name \"my mug\" (or give --labels with --fine-names data.yaml)");
    // No --box: the image is a crop of the instance, the whole image its box.
    const PixelBox whole{0, 0, static_cast<float>(W), static_cast<float>(H)};
    out.push_back({o.box.empty() ? whole : parse_box(o.box), o.name, std::nullopt, ""});
  }
  if (!o.coarse.empty()) {
    const int c = parse_coarse(o.coarse, model_names);
    for (EnrolBox& e : out) e.coarse = c, e.coarse_from = "--coarse";
  }
  return out;
}

}  // namespace auxft::personalize
