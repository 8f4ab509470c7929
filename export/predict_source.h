// What `auxft detect` and `auxft personalize detect` read (--source) and
// where the annotated pictures go, as ultralytics' LoadImagesAndVideos:
//
//   --source      files
//   IMG           the image (any regular file that is not a video or a .txt)
//   VIDEO         the video (.mp4 .avi .mov .mkv .m4v .mpg .mpeg .wmv .webm)
//   DIR           its images and videos (not recursive), sorted
//   'a/*.jpg'     the glob (*, ?, [...]) expanded, images and videos, sorted
//   LIST.txt      one entry per line (each an image, video, folder or glob;
//                 relative to the list's folder); blank and '#' lines skipped
//
// A video is read frame by frame (cv::VideoCapture); its annotated frames go
// to <out>/<stem>.mp4 (cv::VideoWriter, mp4v, the source's fps). Per frame the
// label and crop stem is "<stem>_<frame>" (frame from 1), an image's "<stem>".
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "nn/yolo/postprocess.h"

namespace auxft::exporting {

bool is_video_file(const std::filesystem::path& p);

// The files of --source (see above), in order. Throws std::runtime_error
// naming the source (and the list file's line) when something does not exist
// or nothing is left to process.
std::vector<std::filesystem::path> list_sources(const std::string& source);

// One picture to process: an image file, or one frame of a video.
struct SourceFrame {
  std::filesystem::path path;  // the file
  cv::Mat image;               // BGR
  int64_t frame = 0;           // 1-based frame of a video; 0 for an image
  int64_t frames = 0;          // the video's frame count as its container says (0 = unknown)
  double fps = 0;              // the video's frame rate
  bool is_video() const { return frame > 0; }
  // "<stem>" for an image, "<stem>_<frame>" for a video frame (ultralytics' txt/crop name).
  std::string stem() const;
  // "image 2/5 a.jpg" or "video 1/1 (frame 3/30) v.mp4" (ultralytics' progress prefix).
  std::string describe(size_t index, size_t count) const;
};

// Calls visit(frame, index) for every image and every video frame of files in
// order (index: of the file). A file that cannot be read (an unreadable
// image, a video that does not open) goes to skip(path, why) instead. What
// visit throws propagates.
void for_each_frame(const std::vector<std::filesystem::path>& files,
                    const std::function<void(const SourceFrame&, size_t)>& visit,
                    const std::function<void(const std::filesystem::path&, const std::string&)>& skip);

// The annotated pictures of a run: <out>/<file name> per image, frames
// appended to <out>/<stem>.mp4 per video. A video is written to
// <out>/<stem>.tmp.<pid>.mp4 and renamed into place when the next file starts
// or on close(), after reading it back (a failed write, e.g. a full disk,
// throws "<errno text> writing <out>/<stem>.mp4" and removes the temp file).
// close() must be called at the end of a run: the destructor drops an
// unclosed video (an error stopped the run).
class AnnotatedOutput {
 public:
  explicit AnnotatedOutput(std::filesystem::path out_dir);
  ~AnnotatedOutput();
  AnnotatedOutput(const AnnotatedOutput&) = delete;
  AnnotatedOutput& operator=(const AnnotatedOutput&) = delete;
  // Returns where it went. Throws std::runtime_error when the video cannot be
  // opened for writing, or the previous video cannot be committed.
  std::filesystem::path write(const SourceFrame& f, const cv::Mat& annotated);
  void close();

 private:
  struct Video;
  std::filesystem::path out_;
  std::unique_ptr<Video> video_;
};

// ultralytics' save_one_box(gain 1.02, pad 10): the box grown by 2 % + 10
// pixels per side, clipped, cut out of the image (a copy; empty when the
// clipped box is empty).
cv::Mat crop_box(const cv::Mat& img, const nn::Detection& d);
// Saves crop_box() as <out>/crops/<folder>/<stem>.jpg, or <stem>2.jpg,
// <stem>3.jpg, ... when taken (ultralytics' increment_path). '/' in folder
// becomes '_'. Returns the path; nothing is written for an empty crop.
std::filesystem::path save_crop(const std::filesystem::path& out, const std::string& folder, const std::string& stem,
                                const cv::Mat& img, const nn::Detection& d);

}  // namespace auxft::exporting
