// Sources and annotated outputs of the predict commands (see predict_source.h).
#include "export/predict_source.h"

#include <fcntl.h>
#include <glob.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>
#include <stdexcept>

#include "data/files.h"
#include "data/image.h"
#include "data/image_header.h"
#include "util/atomic_file.h"
#include "util/printable.h"
#include "util/write_error.h"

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

// The frame size the container claims, against the image pixel limit (issue
// 15): a stream of 100000x100000 frames is refused before its first frame is
// decoded. "" when it may be read, or when the container does not say.
std::string video_frame_size_error(const cv::VideoCapture& cap) {
  auto side = [&](int property) -> int64_t {
    constexpr double kMaxSide = 1 << 30;  // keeps width * height in int64 (the limit refuses it anyway)
    const double v = cap.get(property);
    return std::isfinite(v) && v > 0 ? std::llround(std::min(v, kMaxSide)) : 0;
  };
  data::ImageHeader h;
  h.format = "video";
  h.width = side(cv::CAP_PROP_FRAME_WIDTH);
  h.height = side(cv::CAP_PROP_FRAME_HEIGHT);
  if (h.width == 0 || h.height == 0) return {};
  return data::image_pixels_error(h, 0, data::max_image_pixels());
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
    if (const std::string why = video_frame_size_error(cap); !why.empty()) {
      skip(f.path, why);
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

// The annotated video goes to a temp file beside its final name, keeping the
// extension (OpenCV picks the container from it), and is renamed into place
// once complete: a full disk never leaves a torn .mp4 under the final name.
struct AnnotatedOutput::Video {
  fs::path source, target, temp;
  cv::VideoWriter writer;
  int64_t frames = 0;
};

namespace {

// "<out>/<stem>.tmp.<pid>.mp4".
fs::path video_temp_path(const fs::path& target) {
  return target.parent_path() / (target.stem().string() + ".tmp." + std::to_string(::getpid()) + ".mp4");
}

// Creates the (empty) temp file ourselves first: VideoWriter reports no
// errno, so a read-only or full disk is named here ("<errno text> writing <target>").
void create_video_temp(const fs::path& temp, const fs::path& target) {
  const int fd = ::open(temp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) throw std::runtime_error(util::write_error_message(target, errno));
  ::close(fd);
}

// Why a written video is unreadable: VideoWriter drops its write errors
// (FFmpeg's avio error flag is never checked), so append a block to the temp
// file and return the errno that gives (ENOSPC on a full disk); 0 when it
// writes (then the cause was something else).
int probe_write_errno(const fs::path& temp) {
  const int fd = ::open(temp.c_str(), O_WRONLY | O_APPEND | O_CLOEXEC);
  if (fd < 0) return errno;
  const std::array<char, 65536> block{};
  int err = 0;
  for (size_t done = 0; done < block.size() && err == 0;) {
    const ssize_t w = ::write(fd, block.data() + done, block.size() - done);
    if (w < 0) err = errno;
    else done += static_cast<size_t>(w);
  }
  if (::close(fd) != 0 && err == 0) err = errno;
  return err;
}

// The frames a finished video file holds as its container says (0 when
// OpenCV cannot open it: an mp4 whose index, written last, is missing).
int64_t frames_in_video(const fs::path& p) {
  cv::VideoCapture cap(p.string());
  if (!cap.isOpened()) return 0;
  return std::max<int64_t>(0, std::llround(cap.get(cv::CAP_PROP_FRAME_COUNT)));
}

}  // namespace

AnnotatedOutput::AnnotatedOutput(fs::path out_dir) : out_(std::move(out_dir)) {}

AnnotatedOutput::~AnnotatedOutput() {
  // Not closed (an error stopped the run): the unfinished video is dropped.
  if (!video_) return;
  video_->writer.release();
  std::error_code ec;
  fs::remove(video_->temp, ec);
}

void AnnotatedOutput::close() {
  if (!video_) return;
  const std::unique_ptr<Video> v = std::move(video_);
  v->writer.release();
  // Verified by reading it back: the only sign of a failed write.
  const int64_t got = frames_in_video(v->temp);
  if (got != v->frames) {
    const int err = probe_write_errno(v->temp);
    std::error_code ec;
    fs::remove(v->temp, ec);
    throw std::runtime_error(err != 0 ? util::write_error_message(v->target, err)
                                      : v->target.string() + ": the annotated video reads back with " +
                                            std::to_string(got) + " of its " + std::to_string(v->frames) +
                                            " frames (OpenCV VideoWriter, mp4v)");
  }
  util::commit_file(v->temp, v->target, util::Sync::rename_only);  // regenerable, as the annotated images
}

fs::path AnnotatedOutput::write(const SourceFrame& f, const cv::Mat& annotated) {
  fs::create_directories(out_);
  if (!f.is_video()) {
    close();
    return data::write_image_atomic(out_ / f.path.filename(), annotated);
  }
  if (!video_ || video_->source != f.path) {
    close();
    auto v = std::make_unique<Video>();
    v->source = f.path;
    v->target = out_ / (f.path.stem().string() + ".mp4");
    v->temp = video_temp_path(v->target);
    create_video_temp(v->temp, v->target);
    const double fps = f.fps > 0 && std::isfinite(f.fps) ? f.fps : 30.0;
    v->writer.open(v->temp.string(), cv::VideoWriter::fourcc('m', 'p', '4', 'v'), fps, annotated.size());
    if (!v->writer.isOpened()) {
      std::error_code ec;
      fs::remove(v->temp, ec);
      throw std::runtime_error(v->target.string() + ": cannot write the annotated video (OpenCV VideoWriter, mp4v)");
    }
    video_ = std::move(v);
  }
  video_->writer.write(annotated);
  ++video_->frames;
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
