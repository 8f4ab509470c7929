#include "datasets/synth_scene.h"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>

#include "datasets/synth_objects.h"

namespace auxft::datasets::synth {

namespace {

cv::Scalar random_colour(Generator& g) { return cv::Scalar(g.uniform(0, 255), g.uniform(0, 255), g.uniform(0, 255)); }

void draw_background(cv::Mat& img, const SceneSpec& spec, Generator& g) {
  // Two-colour gradient (wall), a "table" band with grain lines, then clutter.
  const cv::Scalar a = random_colour(g), b = random_colour(g);
  const bool vertical = g.uniform() < 0.5;
  for (int y = 0; y < img.rows; ++y) {
    cv::Vec3b* p = img.ptr<cv::Vec3b>(y);
    for (int x = 0; x < img.cols; ++x) {
      const double t = vertical ? y / static_cast<double>(img.rows) : x / static_cast<double>(img.cols);
      for (int k = 0; k < 3; ++k) p[x][k] = cv::saturate_cast<uint8_t>(a[k] + (b[k] - a[k]) * t);
    }
  }
  if (g.uniform() < 0.7) {
    const int top = static_cast<int>(img.rows * g.uniform(0.45, 0.8));
    const cv::Scalar t = random_colour(g);
    cv::rectangle(img, cv::Rect(0, top, img.cols, img.rows - top), t, cv::FILLED);
    const cv::Scalar grain = t * 0.8;
    for (int y = top + 3; y < img.rows; y += 3 + static_cast<int>(g.randint(6)))
      cv::line(img, cv::Point(0, y), cv::Point(img.cols, y + static_cast<int>(g.uniform(-8, 8))), grain, 1);
  }
  const int n = spec.clutter_min + static_cast<int>(g.randint(static_cast<uint64_t>(spec.clutter_max - spec.clutter_min + 1)));
  const int s = std::min(img.cols, img.rows);
  cv::Mat overlay = img.clone();
  for (int i = 0; i < n; ++i) {
    const cv::Point c(static_cast<int>(g.uniform(0, img.cols)), static_cast<int>(g.uniform(0, img.rows)));
    const int r = static_cast<int>(s * g.uniform(0.02, 0.16));
    const cv::Scalar col = random_colour(g);
    cv::Mat& dst = g.uniform() < 0.4 ? overlay : img;  // some shapes half transparent
    switch (g.randint(5)) {
      case 0: cv::rectangle(dst, cv::Rect(c.x - r, c.y - r / 2, 2 * r, r), col, cv::FILLED); break;
      case 1: cv::circle(dst, c, r / 2 + 1, col, cv::FILLED, cv::LINE_AA); break;
      case 2:
        cv::ellipse(dst, c, cv::Size(r, r / 3 + 1), g.uniform(0, 180), 0, 360, col, cv::FILLED, cv::LINE_AA);
        break;
      case 3:
        cv::line(dst, c, c + cv::Point(static_cast<int>(g.uniform(-2, 2) * r), static_cast<int>(g.uniform(-2, 2) * r)),
                 col, 1 + static_cast<int>(g.randint(5)), cv::LINE_AA);
        break;
      default: {
        std::vector<cv::Point> poly;
        for (int k = 0; k < 5; ++k)
          poly.push_back(c + cv::Point(static_cast<int>(g.uniform(-1, 1) * r), static_cast<int>(g.uniform(-1, 1) * r)));
        cv::fillPoly(dst, std::vector<std::vector<cv::Point>>{poly}, col, cv::LINE_AA);
      }
    }
  }
  cv::addWeighted(img, 0.5, overlay, 0.5, 0, img);
}

// Scene-wide bookkeeping: which object owns each pixel (for occlusion).
struct Canvas {
  cv::Mat img;
  cv::Mat owner;                 // CV_32S: -1 background, else index into placed
  std::vector<int64_t> area;     // pixels per placed object when drawn
};

// Warps obj (scaled by s, rotated by deg) so its centre lands at (cx, cy).
// Returns the ROI in the image and the warped image and mask inside it; an
// empty ROI if the object is entirely outside.
struct Warped {
  cv::Rect roi;
  cv::Mat bgr, mask;
  cv::Rect2d full;  // the rotated canvas extent, unclipped
};
Warped warp_object(const ObjectImage& obj, double s, double deg, double cx, double cy, cv::Size img_size) {
  cv::Mat M = cv::getRotationMatrix2D(cv::Point2f(obj.bgr.cols / 2.0f, obj.bgr.rows / 2.0f), deg, s);
  M.at<double>(0, 2) += cx - obj.bgr.cols / 2.0;
  M.at<double>(1, 2) += cy - obj.bgr.rows / 2.0;
  std::vector<cv::Point2f> corners = {{0, 0}, {float(obj.bgr.cols), 0}, {0, float(obj.bgr.rows)},
                                      {float(obj.bgr.cols), float(obj.bgr.rows)}};
  cv::transform(corners, corners, M);
  const cv::Rect2f ext = cv::boundingRect(corners);
  Warped w;
  w.full = cv::Rect2d(ext.x, ext.y, ext.width, ext.height);
  const cv::Rect roi = cv::Rect(static_cast<int>(std::floor(ext.x)), static_cast<int>(std::floor(ext.y)),
                                static_cast<int>(std::ceil(ext.width)) + 2, static_cast<int>(std::ceil(ext.height)) + 2) &
                       cv::Rect(0, 0, img_size.width, img_size.height);
  if (roi.area() <= 0) return w;
  w.roi = roi;
  M.at<double>(0, 2) -= roi.x;
  M.at<double>(1, 2) -= roi.y;
  cv::warpAffine(obj.bgr, w.bgr, M, roi.size(), cv::INTER_LINEAR, cv::BORDER_CONSTANT);
  cv::warpAffine(obj.mask, w.mask, M, roi.size(), cv::INTER_LINEAR, cv::BORDER_CONSTANT);
  return w;
}

// Pixels of each earlier object that the warped mask would cover.
bool covers_too_much(const Canvas& cv_, const Warped& w, double max_covered) {
  std::vector<int64_t> hidden(cv_.area.size(), 0);
  for (int y = 0; y < w.roi.height; ++y) {
    const uint8_t* m = w.mask.ptr<uint8_t>(y);
    const int* o = cv_.owner.ptr<int>(y + w.roi.y) + w.roi.x;
    for (int x = 0; x < w.roi.width; ++x)
      if (m[x] > 127 && o[x] >= 0) ++hidden[static_cast<size_t>(o[x])];
  }
  for (size_t i = 0; i < hidden.size(); ++i)
    if (cv_.area[i] > 0 && hidden[i] > max_covered * cv_.area[i]) return true;
  return false;
}

// Alpha-blends the warped object in; marks its pixels as owned by `id`
// (id < 0: an occluder, which owns nothing). Returns its box (image coords).
cv::Rect2d blend(Canvas& c, const Warped& w, int id) {
  int64_t n = 0;
  int x0 = w.roi.width, y0 = w.roi.height, x1 = -1, y1 = -1;
  for (int y = 0; y < w.roi.height; ++y) {
    const uint8_t* m = w.mask.ptr<uint8_t>(y);
    const cv::Vec3b* s = w.bgr.ptr<cv::Vec3b>(y);
    cv::Vec3b* d = c.img.ptr<cv::Vec3b>(y + w.roi.y) + w.roi.x;
    int* o = c.owner.ptr<int>(y + w.roi.y) + w.roi.x;
    for (int x = 0; x < w.roi.width; ++x) {
      if (!m[x]) continue;
      const int a = m[x];
      for (int k = 0; k < 3; ++k) d[x][k] = static_cast<uint8_t>((s[x][k] * a + d[x][k] * (255 - a) + 127) / 255);
      if (a > 127) {
        o[x] = id;
        ++n;
        x0 = std::min(x0, x), y0 = std::min(y0, y), x1 = std::max(x1, x), y1 = std::max(y1, y);
      }
    }
  }
  if (id >= 0) c.area[static_cast<size_t>(id)] = n;
  if (x1 < 0) return {};
  return cv::Rect2d(w.roi.x + x0, w.roi.y + y0, x1 - x0 + 1, y1 - y0 + 1);
}

void draw_poster(Canvas& c, std::vector<PlacedObject>& placed, World world, uint64_t seed, Generator& g) {
  const int s = std::min(c.img.cols, c.img.rows);
  const int ph = static_cast<int>(s * g.uniform(0.3, 0.45)), pw = static_cast<int>(ph * g.uniform(0.7, 1.0));
  const int x = static_cast<int>(g.uniform(0, c.img.cols - pw)), y = static_cast<int>(g.uniform(0, c.img.rows - ph));
  cv::rectangle(c.img, cv::Rect(x, y, pw, ph), cv::Scalar(30, 30, 30), cv::FILLED);
  cv::rectangle(c.img, cv::Rect(x + 4, y + 4, pw - 8, ph - 8), cv::Scalar(g.uniform(180, 250), g.uniform(180, 250), g.uniform(180, 250)), cv::FILLED);
  ObjectRequest r;
  r.cls = static_cast<int>(g.randint(kNumCoarse));
  r.instance = static_cast<int>(g.randint(1000));
  r.display = static_cast<int>(g.randint(synth_classes()[static_cast<size_t>(r.cls)].display_names.size()));
  const ObjectImage obj = render_object(synth_classes()[static_cast<size_t>(r.cls)], appearance_of(world, seed, r.cls, r.instance), true);
  const double scale = (ph * 0.7) / kCanvasH;
  const Warped w = warp_object(obj, scale, 0.0, x + pw / 2.0, y + ph / 2.0, c.img.size());
  if (w.roi.area() <= 0) return;
  const int id = static_cast<int>(placed.size());
  c.area.push_back(0);
  PlacedObject p;
  p.req = r;
  p.depiction = true;
  p.box = blend(c, w, id);
  placed.push_back(p);
}

}  // namespace

Scene compose_scene(const SceneSpec& spec, uint64_t seed, Generator& g) {
  Canvas c;
  c.img = cv::Mat(spec.height, spec.width, CV_8UC3);
  c.owner = cv::Mat(spec.height, spec.width, CV_32S, cv::Scalar(-1));
  draw_background(c.img, spec, g);
  std::vector<PlacedObject> placed;
  for (int i = 0; i < spec.posters; ++i) draw_poster(c, placed, spec.world, seed, g);
  const double s = std::min(spec.width, spec.height);
  for (const ObjectRequest& r : spec.objects) {
    const SynthClass& cls = synth_classes()[static_cast<size_t>(r.cls)];
    const ObjectImage obj = render_object(cls, appearance_of(spec.world, seed, r.cls, r.instance));
    for (int attempt = 0; attempt < 12; ++attempt) {
      const double scale = s * g.uniform(spec.min_size, spec.max_size) / kCanvasH;
      const double deg = cls.shape == Shape::kBall ? g.uniform(0, 360) : g.uniform(-spec.max_rotation_deg, spec.max_rotation_deg);
      const double half_w = obj.bgr.cols * scale / 2, half_h = obj.bgr.rows * scale / 2;
      const double out = spec.max_outside;
      const double cx = g.uniform(half_w * (1 - 2 * out), spec.width - half_w * (1 - 2 * out));
      const double cy = g.uniform(half_h * (1 - 2 * out), spec.height - half_h * (1 - 2 * out));
      const Warped w = warp_object(obj, scale, deg, cx, cy, c.img.size());
      if (w.roi.area() <= 0 || covers_too_much(c, w, spec.max_covered)) continue;
      const int id = static_cast<int>(placed.size());
      c.area.push_back(0);
      PlacedObject p;
      p.req = r;
      p.box = blend(c, w, id);
      if (p.box.area() <= 4) {  // only a sliver inside the frame: undo the bookkeeping
        c.area.back() = 0;
        c.owner.setTo(-2, c.owner == id);
        c.area.pop_back();
        continue;
      }
      const cv::Rect2d frame(0, 0, spec.width, spec.height);
      p.truncated = (w.full & frame).area() < w.full.area() - 1e-6 &&
                    (p.box.x <= 0 || p.box.y <= 0 || p.box.br().x >= spec.width || p.box.br().y >= spec.height);
      placed.push_back(p);
      break;
    }
  }
  // Foreground occluders: small bars in front of objects, bounded like objects.
  const int n_occ = static_cast<int>(g.randint(static_cast<uint64_t>(spec.occluders_max + 1)));
  for (int i = 0; i < n_occ; ++i) {
    ObjectImage bar;
    const int bw = static_cast<int>(kCanvasH * g.uniform(0.1, 0.25));
    bar.bgr = cv::Mat(kCanvasH, bw, CV_8UC3, random_colour(g));
    bar.mask = cv::Mat(kCanvasH, bw, CV_8U, cv::Scalar(255));
    const Warped w = warp_object(bar, s * g.uniform(0.15, 0.4) / kCanvasH, g.uniform(0, 180), g.uniform(0, spec.width),
                                 g.uniform(0, spec.height), c.img.size());
    if (w.roi.area() > 0 && !covers_too_much(c, w, spec.max_covered)) blend(c, w, -2);
  }
  for (size_t i = 0; i < placed.size(); ++i) {
    const int64_t visible = cv::countNonZero(c.owner == static_cast<int>(i));
    placed[i].occluded = c.area[i] > 0 && visible < 0.9 * c.area[i];
  }
  // Real objects first, then depictions, in request order.
  Scene scene;
  scene.image = c.img;
  for (const auto& p : placed)
    if (!p.depiction) scene.objects.push_back(p);
  for (const auto& p : placed)
    if (p.depiction) scene.objects.push_back(p);
  return scene;
}

void apply_lighting(cv::Mat& bgr, Lighting light, Generator& g) {
  double gain = 1, bias = 0, gamma = 1, sigma = 3;
  switch (light) {
    case Lighting::kNormal: gain = g.uniform(0.85, 1.1), bias = g.uniform(-10, 10); break;
    case Lighting::kLight: gain = g.uniform(1.05, 1.3), bias = g.uniform(5, 25), sigma = 2.5; break;
    case Lighting::kDark: gain = g.uniform(0.28, 0.5), bias = g.uniform(-5, 5), gamma = 1.3, sigma = 6; break;
  }
  const double gx = g.uniform(-0.35, 0.35), gy = g.uniform(-0.35, 0.35);
  const double tint[3] = {1 + g.uniform(-0.08, 0.08), 1 + g.uniform(-0.05, 0.05), 1 + g.uniform(-0.08, 0.08)};
  cv::Mat noise(bgr.size(), CV_32FC3);
  cv::RNG rng(g.next_u64());
  rng.fill(noise, cv::RNG::NORMAL, 0.0, sigma);
  for (int y = 0; y < bgr.rows; ++y) {
    cv::Vec3b* p = bgr.ptr<cv::Vec3b>(y);
    const cv::Vec3f* nz = noise.ptr<cv::Vec3f>(y);
    for (int x = 0; x < bgr.cols; ++x) {
      const double f = 1 + gx * (x / double(bgr.cols) - 0.5) + gy * (y / double(bgr.rows) - 0.5);
      for (int k = 0; k < 3; ++k) {
        double v = p[x][k] / 255.0;
        if (gamma != 1) v = std::pow(v, gamma);
        p[x][k] = cv::saturate_cast<uint8_t>(v * 255.0 * gain * f * tint[k] + bias + nz[x][k]);
      }
    }
  }
}

}  // namespace auxft::datasets::synth
