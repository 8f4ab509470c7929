// Sources and annotated outputs of the predict commands (see predict_source.h).
#include "export/predict_source.h"

#include <glob.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>
#include <stdexcept>

#include "data/files.h"
#include "data/image.h"
#include "util/printable.h"

namespace auxft::exporting {
namespace fs = std::filesystem;
namespace {

std::string lower_ext(const fs::path& p) {
  std::string e = p.extension().string();
  std::transform(e.begin(), e.end(), e.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return e;
}

bool is_glob(const std::string& s) { return s.find_first_of("*?[") != std::string::npos; }

bool is_media(const fs::path& p) { return data::is_image_file(p) || is_video_file(p); }

std::vector<fs::path> expand_glob(const std::string& pattern) {
  glob_t g{};
  const int rc = ::glob(pattern.c_str(), 0, nullptr, &g);
  std::vector<fs::path> out;
  if (rc == 0)
    for (size_t i = 0; i < g.gl_pathc; ++i)
      if (fs::is_regular_file(g.gl_pathv[i]) && is_media(g.gl_pathv[i])) out.emplace_back(g.gl_pathv[i]);
  ::globfree(&g);
  std::sort(out.begin(), out.end());
  return out;
}

std::vector<fs::path> folder_media(const fs::path& dir) {
  std::vector<fs::path> out;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.is_regular_file() && is_media(e.path())) out.push_back(e.path());
  std::sort(out.begin(), out.end());
  return out;
}

// One entry (a path, folder or glob) -> files; `where` names it in errors.
std::vector<fs::path> expand_entry(const std::string& entry, const std::string& where) {
  if (is_glob(entry)) {
    std::vector<fs::path> files = expand_glob(entry);
    if (files.empty()) throw std::runtime_error(where + ": the glob '" + entry + "' matches no image or video");
    return files;
  }
  const fs::path p(entry);
  if (fs::is_directory(p)) return folder_media(p);
  if (fs::is_regular_file(p)) return {p};
  throw std::runtime_error(where + ": '" + entry + "': no such file or directory");
}

std::vector<fs::path> expand_list(const fs::path& list) {
  std::ifstream in(list);
  if (!in) throw std::runtime_error("source " + list.string() + ": cannot read the list file");
  std::vector<fs::path> out;
  int line_no = 0;
  for (std::string line; std::getline(in, line);) {
    ++line_no;
    line.erase(0, line.find_first_not_of(" \t\r"));
    line.erase(line.find_last_not_of(" \t\r") + 1);
    if (line.empty() || line[0] == '#') continue;
    const fs::path p(line);
    const std::string entry = p.is_absolute() ? line : (list.parent_path() / p).string();
    for (fs::path& f : expand_entry(entry, "source " + list.string() + ":" + std::to_string(line_no)))
      out.push_back(std::move(f));
  }
  return out;
}

}  // namespace

bool is_video_file(const fs::path& p) {
  static const std::array<const char*, 9> kVideo = {".mp4", ".avi", ".mov", ".mkv", ".m4v",
                                                    ".mpg", ".mpeg", ".wmv", ".webm"};
  const std::string e = lower_ext(p);
  return std::find(kVideo.begin(), kVideo.end(), e) != kVideo.end();
}

std::vector<fs::path> list_sources(const std::string& source) {
  const fs::path p(source);
  std::vector<fs::path> files;
  if (!is_glob(source) && fs::is_regular_file(p) && lower_ext(p) == ".txt")
    files = expand_list(p);
  else
    files = expand_entry(source, "source");
  if (files.empty()) throw std::runtime_error("source " + source + ": no images or videos found");
  return files;
}

std::string SourceFrame::stem() const {
  const std::string s = path.stem().string();
  return is_video() ? s + "_" + std::to_string(frame) : s;
}

std::string SourceFrame::describe(size_t index, size_t count) const {
  const std::string n = std::to_string(index + 1) + "/" + std::to_string(count);
  if (!is_video()) return "image " + n + " " + path.string();
  return "video " + n + " (frame " + std::to_string(frame) + "/" + (frames > 0 ? std::to_string(frames) : "?") + ") " +
         path.string();
}

void for_each_frame(const std::vector<fs::path>& files, const std::function<void(const SourceFrame&, size_t)>& visit,
                    const std::function<void(const fs::path&, const std::string&)>& skip) {
  for (size_t i = 0; i < files.size(); ++i) {
    SourceFrame f;
    f.path = files[i];
    if (!is_video_file(f.path)) {
      try {
        f.image = data::read_image(f.path.string());
      } catch (const std::exception& e) {
        skip(f.path, e.what());
        continue;
      }
      visit(f, i);
      continue;
    }
    cv::VideoCapture cap(f.path.string());
    if (!cap.isOpened()) {
      skip(f.path, "cannot open the video (OpenCV VideoCapture)");
      continue;
    }
    f.frames = std::max<int64_t>(0, std::llround(cap.get(cv::CAP_PROP_FRAME_COUNT)));
    f.fps = cap.get(cv::CAP_PROP_FPS);
    int64_t n = 0;
    while (cap.read(f.image) && !f.image.empty()) {
      f.frame = ++n;
      visit(f, i);
    }
    if (n == 0) skip(f.path, "the video has no readable frame");
  }
}

struct AnnotatedOutput::Video {
  fs::path source, target;
  cv::VideoWriter writer;
};

AnnotatedOutput::AnnotatedOutput(fs::path out_dir) : out_(std::move(out_dir)) {}
AnnotatedOutput::~AnnotatedOutput() { close(); }

void AnnotatedOutput::close() {
  if (video_) video_->writer.release();
  video_.reset();
}

fs::path AnnotatedOutput::write(const SourceFrame& f, const cv::Mat& annotated) {
  fs::create_directories(out_);
  if (!f.is_video()) {
    close();
    return data::write_image_atomic(out_ / f.path.filename(), annotated);
  }
  if (!video_ || video_->source != f.path) {
    close();
    video_ = std::make_unique<Video>();
    video_->source = f.path;
    video_->target = out_ / (f.path.stem().string() + ".mp4");
    const double fps = f.fps > 0 && std::isfinite(f.fps) ? f.fps : 30.0;
    video_->writer.open(video_->target.string(), cv::VideoWriter::fourcc('m', 'p', '4', 'v'), fps, annotated.size());
    if (!video_->writer.isOpened())
      throw std::runtime_error(video_->target.string() + ": cannot write the annotated video (OpenCV VideoWriter, mp4v)");
  }
  video_->writer.write(annotated);
  return video_->target;
}

cv::Mat crop_box(const cv::Mat& img, const nn::Detection& d) {
  // xyxy -> xywh, w, h * 1.02 + 10, back to xyxy, truncated (torch .long()), clipped.
  const float cx = (d.x1 + d.x2) / 2, cy = (d.y1 + d.y2) / 2;
  const float w = (d.x2 - d.x1) * 1.02f + 10, h = (d.y2 - d.y1) * 1.02f + 10;
  auto clip = [](float v, int hi) { return std::clamp(static_cast<int>(v), 0, hi); };
  const int x0 = clip(cx - w / 2, img.cols), x1 = clip(cx + w / 2, img.cols);
  const int y0 = clip(cy - h / 2, img.rows), y1 = clip(cy + h / 2, img.rows);
  if (x1 <= x0 || y1 <= y0) return {};
  return img(cv::Range(y0, y1), cv::Range(x0, x1)).clone();
}

fs::path save_crop(const fs::path& out, const std::string& folder, const std::string& stem, const cv::Mat& img,
                   const nn::Detection& d) {
  const cv::Mat crop = crop_box(img, d);
  if (crop.empty()) return {};
  // A class name is data: "..", "a/b" or control bytes must not pick the folder.
  const fs::path base = out / "crops" / util::safe_file_component(folder);
  fs::create_directories(base);
  fs::path p = base / (stem + ".jpg");
  for (int n = 2; fs::exists(p); ++n) p = base / (stem + std::to_string(n) + ".jpg");
  return data::write_image_atomic(p, crop);
}

}  // namespace auxft::exporting
