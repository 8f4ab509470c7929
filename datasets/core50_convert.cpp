#include "datasets/core50_convert.h"

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <map>
#include <regex>
#include <sstream>
#include <stdexcept>

#include "util/progress.h"

namespace auxft::datasets {

using data::data_error;

namespace {

constexpr int kFrameSize = 350;  // core50_350x350 frames; the boxes use their pixels

struct Box {
  int xmin, ymin, xmax, ymax;  // inclusive pixel corners
};

struct Frame {
  fs::path image;
  std::string name;  // C_SS_OO_FFF.png
  std::string row;
};

// "sN" / "oN" -> N (> 0), else 0.
int numbered_dir(const std::string& name, char prefix) {
  if (name.size() < 2 || name[0] != prefix) return 0;
  for (size_t i = 1; i < name.size(); ++i)
    if (name[i] < '0' || name[i] > '9') return 0;
  return name.size() > 4 ? 0 : std::stoi(name.substr(1));
}

std::vector<std::pair<int, fs::path>> numbered_dirs(const fs::path& dir, char prefix) {
  std::vector<std::pair<int, fs::path>> out;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.is_directory())
      if (const int n = numbered_dir(e.path().filename().string(), prefix); n > 0) out.emplace_back(n, e.path());
  std::sort(out.begin(), out.end());
  return out;
}

fs::path find_image_root(const fs::path& src) {
  std::error_code ec;
  if (fs::is_directory(src / "core50_350x350", ec)) return src / "core50_350x350";
  if (fs::is_directory(src, ec) && !numbered_dirs(src, 's').empty()) return src;
  data_error(src.string(), 0, "no CORe50 frames here (expected core50_350x350/sN/oM/ or sN/oM/ under --src)");
}

fs::path find_bbox_root(const Core50ConvertOptions& opt, const fs::path& images) {
  std::error_code ec;
  if (!opt.bbox.empty()) {
    if (!fs::is_directory(opt.bbox, ec)) data_error(opt.bbox, 0, "the --bbox folder does not exist");
    return opt.bbox;
  }
  std::string tried;
  for (const fs::path& p : {fs::path(opt.src) / "bbox", images.parent_path() / "bbox"}) {
    if (fs::is_directory(p, ec)) return p;
    tried += (tried.empty() ? "" : ", ") + p.string();
  }
  data_error(tried, 0, "no CORe50 bbox folder (bbox.zip extracted: bbox/sN/CropC_oM.txt); give it with --bbox");
}

// frame -> box of one CropC file; throws "file:line: ..." on a malformed line.
std::map<int, Box> read_bbox_file(const fs::path& path) {
  std::ifstream in(path);
  if (!in) data_error(path.string(), 0, "cannot open the box file");
  static const std::regex kLine(R"(\s*Color(\d+)\s*:\s*(-?\d+)\s+(-?\d+)\s+(-?\d+)\s+(-?\d+)\s*)");
  std::map<int, Box> boxes;
  std::string line;
  for (int64_t n = 1; std::getline(in, line); ++n) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.find_first_not_of(" \t") == std::string::npos) continue;
    std::smatch m;
    if (!std::regex_match(line, m, kLine))
      data_error(path.string(), n, "expected 'Color<frame>: xmin ymin xmax ymax' (integers), got '" + line + "'");
    const int frame = std::stoi(m[1]);
    const Box b{std::stoi(m[2]), std::stoi(m[3]), std::stoi(m[4]), std::stoi(m[5])};
    if (b.xmin > b.xmax || b.ymin > b.ymax)
      data_error(path.string(), n, "box has min > max: '" + line + "'");
    if (!boxes.emplace(frame, b).second) data_error(path.string(), n, "frame " + std::to_string(frame) + " listed twice");
  }
  return boxes;
}

fs::path bbox_file(const fs::path& bbox_root, int session, int object) {
  const fs::path dir = bbox_root / ("s" + std::to_string(session));
  char padded[32];
  std::snprintf(padded, sizeof padded, "CropC_o%02d.txt", object);
  const fs::path plain = dir / ("CropC_o" + std::to_string(object) + ".txt");
  std::error_code ec;
  if (fs::is_regular_file(plain, ec)) return plain;
  if (fs::is_regular_file(dir / padded, ec)) return dir / padded;
  data_error(plain.string(), 0, "the box file of session " + std::to_string(session) + ", object " +
                                    std::to_string(object) + " is missing (also tried " + padded + ")");
}

// Width and height from a PNG's IHDR chunk (no decode).
std::pair<int, int> png_size(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  unsigned char h[24] = {};
  in.read(reinterpret_cast<char*>(h), sizeof h);
  static const unsigned char kSig[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  if (in.gcount() != 24 || !std::equal(kSig, kSig + 8, h) || std::string(h + 12, h + 16) != "IHDR")
    data_error(path.string(), 0, "not a PNG image (cannot read its size)");
  const auto be32 = [&](int o) { return (h[o] << 24) | (h[o + 1] << 16) | (h[o + 2] << 8) | h[o + 3]; };
  return {be32(16), be32(20)};
}

struct Scan {
  std::map<int, std::vector<Frame>> by_object;  // object number -> frames, session then frame order
  std::vector<int> sessions;
};

// The kept colour frames of one object's session folder, frame order.
std::vector<std::pair<int, fs::path>> session_frames(const fs::path& dir, int session, int object) {
  char prefix[16];
  std::snprintf(prefix, sizeof prefix, "C_%02d_%02d_", session, object);
  static const std::regex kName(R"(C_(\d\d)_(\d\d)_(\d{3})\.png)");
  std::vector<std::pair<int, fs::path>> out;
  for (const auto& e : fs::directory_iterator(dir)) {
    const std::string name = e.path().filename().string();
    if (name.rfind("C_", 0) != 0) continue;  // depth frames D_*, notes
    std::smatch m;
    if (!std::regex_match(name, m, kName) || name.rfind(prefix, 0) != 0)
      data_error(e.path().string(), 0, std::string("a colour frame in s") + std::to_string(session) + "/o" +
                                           std::to_string(object) + " must be named " + prefix + "FFF.png");
    out.emplace_back(std::stoi(m[3]), e.path());
  }
  std::sort(out.begin(), out.end());
  return out;
}

Scan scan_frames(const Core50ConvertOptions& opt, const fs::path& images, const fs::path& bbox_root,
                 const EvalMeta& meta, Core50ConvertReport& rep) {
  Scan scan;
  std::vector<std::pair<int, fs::path>> sessions = numbered_dirs(images, 's');
  if (!opt.sessions.empty()) {
    std::vector<std::pair<int, fs::path>> chosen;
    for (int s : opt.sessions) {
      const auto it = std::find_if(sessions.begin(), sessions.end(), [&](const auto& p) { return p.first == s; });
      if (it == sessions.end()) data_error((images / ("s" + std::to_string(s))).string(), 0, "session folder missing");
      chosen.push_back(*it);
    }
    std::sort(chosen.begin(), chosen.end());
    sessions = chosen;
  }
  Progress bar("core50 sessions", static_cast<int64_t>(sessions.size()), "", opt.quiet ? nullptr : stderr);
  for (const auto& [s, sdir] : sessions) {
    scan.sessions.push_back(s);
    for (const auto& [o, odir] : numbered_dirs(sdir, 'o')) {
      if (static_cast<size_t>(o) > meta.fine_names.size())
        data_error(odir.string(), 0, "object o" + std::to_string(o) + " has no fine class: the meta " + meta.file +
                                         " lists " + std::to_string(meta.fine_names.size()));
      const fs::path bfile = bbox_file(bbox_root, s, o);
      const std::map<int, Box> boxes = read_bbox_file(bfile);
      const auto frames = session_frames(odir, s, o);
      int kept = 0;
      for (size_t i = 0; i < frames.size(); i += static_cast<size_t>(opt.frame_step)) {
        if (opt.max_frames > 0 && kept >= opt.max_frames) break;
        const auto& f = frames[i].first;  // not a structured binding: clang < 16 cannot capture one in skip
        const auto& path = frames[i].second;
        const std::string name = path.filename().string();
        const auto it = boxes.find(f);
        const auto [w, h] = png_size(path);
        if (w != kFrameSize || h != kFrameSize)
          data_error(path.string(), 0, "frame is " + std::to_string(w) + "x" + std::to_string(h) +
                                           "; CORe50 boxes are for the 350x350 frames (core50_350x350.zip, not the "
                                           "128x128 crops)");
        const auto skip = [&](int64_t& counter, const std::string& why) {
          ++counter;
          if (rep.skipped_examples.size() < 5) rep.skipped_examples.push_back(path.string() + ": " + why);
        };
        if (it == boxes.end()) {
          skip(rep.no_box, "no line Color" + std::to_string(f) + " in " + bfile.string());
          continue;
        }
        const Box& b = it->second;
        const int x0 = std::max(b.xmin, 0), y0 = std::max(b.ymin, 0);
        const int x1 = std::min(b.xmax + 1, w), y1 = std::min(b.ymax + 1, h);
        if (x1 <= x0 || y1 <= y0) {
          skip(rep.box_outside, "box outside the " + std::to_string(w) + "x" + std::to_string(h) + " image");
          continue;
        }
        scan.by_object[o].push_back({path, name, yolo_row(o - 1, x0, y0, x1, y1, w, h)});
        ++kept;
      }
    }
    bar.advance();
  }
  return scan;
}

std::string episodes_text(const Scan& scan, const Core50ConvertOptions& opt, int shots) {
  std::vector<std::pair<std::vector<std::string>, std::vector<std::string>>> eps;
  for (int e = 0; e < opt.episodes; ++e) {
    std::vector<std::string> train, val;
    for (const auto& [o, frames] : scan.by_object) {
      const EpisodeDraw d = draw_episode(opt.seed, shots, e, o - 1, frames.size(), static_cast<size_t>(opt.queries));
      for (size_t i : d.support) train.push_back(frames[i].name);
      for (size_t i : d.query) val.push_back(frames[i].name);
    }
    eps.emplace_back(std::move(train), std::move(val));
  }
  return episodes_json(eps);
}

void check_options(const Core50ConvertOptions& opt) {
  const auto need = [](bool ok, const std::string& what) {
    if (!ok) throw std::invalid_argument(what);
  };
  need(opt.episodes >= 1, "--episodes must be >= 1, got " + std::to_string(opt.episodes));
  need(opt.frame_step >= 1, "--frame-step must be >= 1, got " + std::to_string(opt.frame_step));
  need(opt.max_frames >= 0, "--max-frames must be >= 0, got " + std::to_string(opt.max_frames));
  need(opt.queries >= 0, "--queries must be >= 0, got " + std::to_string(opt.queries));
  need(!opt.shots.empty(), "--shots needs at least one value");
  for (int s : opt.shots) need(s >= 1, "--shots values must be >= 1, got " + std::to_string(s));
}

nlohmann::json inputs_json(const Core50ConvertOptions& opt, const fs::path& images, const fs::path& bbox,
                           const EvalMeta& meta, const std::vector<int>& sessions) {
  return {{"src", fs::absolute(images).lexically_normal().string()},
          {"bbox", fs::absolute(bbox).lexically_normal().string()},
          {"meta_fnv1a64", meta.hash},
          {"sessions", sessions},
          {"frame_step", opt.frame_step},
          {"max_frames", opt.max_frames},
          {"shots", opt.shots},
          {"episodes", opt.episodes},
          {"queries", opt.queries},
          {"seed", opt.seed}};
}

}  // namespace

Core50ConvertReport convert_core50(const Core50ConvertOptions& opt) {
  check_options(opt);
  const fs::path images = find_image_root(opt.src);
  const fs::path bbox_root = find_bbox_root(opt, images);
  const EvalMeta meta = load_eval_meta(opt.meta, "core50.yaml");
  Core50ConvertReport rep;
  rep.out = opt.out;
  const Scan scan = scan_frames(opt, images, bbox_root, meta, rep);
  if (scan.by_object.empty()) data_error(images.string(), 0, "no frame with a box was found");
  const int max_shots = *std::max_element(opt.shots.begin(), opt.shots.end());
  for (const auto& [o, frames] : scan.by_object)
    if (frames.size() <= static_cast<size_t>(max_shots))
      data_error(images.string(), 0, "object o" + std::to_string(o) + " has " + std::to_string(frames.size()) +
                                          " kept frames; " + std::to_string(max_shots) + " support shots need at least " +
                                          std::to_string(max_shots + 1));

  ConvertPlan plan;
  for (const auto& [o, frames] : scan.by_object)
    for (const auto& f : frames) {
      plan.images.push_back({f.image, "train/images/" + f.name});
      plan.texts.emplace_back("train/labels/" + fs::path(f.name).stem().string() + ".txt", f.row);
      ++rep.frames;
    }
  std::vector<int> shots = opt.shots;
  std::sort(shots.begin(), shots.end());
  shots.erase(std::unique(shots.begin(), shots.end()), shots.end());
  for (int s : shots) plan.texts.emplace_back("episodes_" + std::to_string(s) + "shot.json", episodes_text(scan, opt, s));
  plan.texts.emplace_back("data.yaml", eval_meta_yaml(meta,
                                                      "CORe50 written by `auxft data core50` from " + images.string() +
                                                          "\nclass names and idmap from " + meta.file,
                                                      "train/images"));
  rep.sessions = static_cast<int>(scan.sessions.size());
  rep.objects = static_cast<int>(scan.by_object.size());
  Core50ConvertOptions canon = opt;
  canon.shots = shots;
  rep.write = write_plan(opt.out, "core50", inputs_json(canon, images, bbox_root, meta, scan.sessions), opt.replace,
                         plan, opt.place, opt.quiet);
  return rep;
}

std::string format_report(const Core50ConvertReport& r) {
  std::string s = "CORe50: " + std::to_string(r.sessions) + " sessions, " + std::to_string(r.objects) + " objects, " +
                  std::to_string(r.frames) + " frames -> " + r.out + " (" + r.write.output_state + "; " +
                  std::to_string(r.write.files_written) + " files written, " + std::to_string(r.write.files_removed) +
                  " removed)\n";
  if (r.no_box + r.box_outside > 0) {
    s += "skipped " + std::to_string(r.no_box) + " frames without a box line and " + std::to_string(r.box_outside) +
         " with a box outside the image, e.g.:\n";
    for (const auto& e : r.skipped_examples) s += "  " + e + "\n";
  }
  s += "evaluate with: auxft eval fewshot --dataset core50 --root " + r.out + " --shots 1,5 --model M --base-model B ...\n";
  return s;
}

}  // namespace auxft::datasets
