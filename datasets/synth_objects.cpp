#include "datasets/synth_objects.h"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>

#include "core/random.h"

namespace auxft::datasets::synth {

const std::vector<SynthClass>& synth_classes() {
  // Display names are OpenImages ones that the AuXFT remap table contains;
  // two-name classes exercise its many-to-one mapping (Mug + Coffee cup -> mug).
  static const std::vector<SynthClass> classes = {
      {"bottle", Shape::kBottle, {"Bottle"}, false},
      {"mug", Shape::kMug, {"Mug", "Coffee cup"}, false},
      {"ball", Shape::kBall, {"Tennis ball", "Football"}, false},
      {"book", Shape::kBook, {"Book"}, false},
      {"clock", Shape::kClock, {"Alarm clock", "Clock"}, false},
      {"phone", Shape::kPhone, {"Mobile phone"}, false},
      {"cone", Shape::kCone, {"Traffic cone"}, true},
  };
  return classes;
}

cv::Vec3b hsv_colour(double h, double s, double v) {
  h = std::fmod(h, 360.0);
  if (h < 0) h += 360.0;
  cv::Mat hsv(1, 1, CV_8UC3, cv::Scalar(h / 2.0, s * 255.0, v * 255.0)), bgr;  // OpenCV H is 0..179
  cv::cvtColor(hsv, bgr, cv::COLOR_HSV2BGR);
  return bgr.at<cv::Vec3b>(0, 0);
}

namespace {

cv::Vec3b lerp(const cv::Vec3b& a, const cv::Vec3b& b, double t) {
  cv::Vec3b r;
  for (int k = 0; k < 3; ++k) r[k] = cv::saturate_cast<uint8_t>(a[k] + (b[k] - a[k]) * t);
  return r;
}

// Pattern value in [0, 1] at canvas point (x, y): 0 -> c1, 1 -> c2.
struct PatternField {
  const Appearance& a;
  cv::Mat blotch;  // low-frequency noise for kBlotches (CV_32F, canvas size)
  double operator()(int x, int y) const {
    const double ca = std::cos(a.angle), sa = std::sin(a.angle);
    const double u = x * ca + y * sa, v = -x * sa + y * ca;
    const double p = a.period;
    switch (a.pattern) {
      case Pattern::kSolid: return 0.0;
      case Pattern::kStripes: return std::fmod(std::floor(y / p), 2.0) == 0 ? 0.0 : 1.0;
      case Pattern::kDiagonal: return std::fmod(std::floor(u / p) + 1e4, 2.0) < 1 ? 0.0 : 1.0;
      case Pattern::kChecker:
        return static_cast<int64_t>(std::floor(u / p) + std::floor(v / p) + 1e4) % 2 == 0 ? 0.0 : 1.0;
      case Pattern::kDots: {
        const double du = std::fmod(u / p + 1e4, 1.0) - 0.5, dv = std::fmod(v / p + 1e4, 1.0) - 0.5;
        return du * du + dv * dv < 0.09 ? 1.0 : 0.0;
      }
      case Pattern::kGradient: return std::clamp(y / static_cast<double>(kCanvasH), 0.0, 1.0);
      case Pattern::kRings: {
        const double r = std::hypot(x - kCanvasH * 0.5, y - kCanvasH * 0.5);
        return std::fmod(std::floor(r / p), 2.0) == 0 ? 0.0 : 1.0;
      }
      case Pattern::kBlotches: return blotch.at<float>(y, x) > 0.5f ? 1.0 : 0.0;
    }
    return 0.0;
  }
};

// Shading factor (0.6 .. 1.15) giving a round look: cylinder, sphere or flat.
double shade(Shape shape, double u, double v) {
  switch (shape) {
    case Shape::kBottle:
    case Shape::kMug:
    case Shape::kCone: return 0.62 + 0.5 * std::sin(M_PI * std::clamp(u, 0.0, 1.0)) - 0.05 * v;
    case Shape::kBall:
    case Shape::kClock: {
      const double du = u - 0.38, dv = v - 0.35;
      return 1.15 - 0.6 * std::min(1.0, du * du + dv * dv);
    }
    default: return 1.02 - 0.12 * u - 0.08 * v;
  }
}

// The instance's small marks, drawn over `region` only (world v2).
void draw_marks(cv::Mat& bgr, const cv::Mat& region, const Appearance& a, const cv::Rect& extent) {
  cv::Mat marks = cv::Mat::zeros(bgr.size(), CV_8U);
  for (const Mark& m : a.marks) {
    const cv::Point c(extent.x + static_cast<int>(m.u * extent.width), extent.y + static_cast<int>(m.v * extent.height));
    const int r = std::max(2, static_cast<int>(m.size * kCanvasH / 2));
    if (m.square) cv::rectangle(marks, cv::Rect(c.x - r, c.y - r, 2 * r, 2 * r), cv::Scalar(255), cv::FILLED);
    else cv::circle(marks, c, r, cv::Scalar(255), cv::FILLED, cv::LINE_AA);
  }
  const cv::Mat mc(bgr.size(), CV_8UC3, cv::Scalar(a.mark_colour[0], a.mark_colour[1], a.mark_colour[2]));
  mc.copyTo(bgr, marks & region);
}

// Whether the pattern applies at extent-relative point (u, v).
bool in_placement(Placement p, double u, double v) {
  switch (p) {
    case Placement::kWhole: return true;
    case Placement::kTop: return v < 0.5;
    case Placement::kBottom: return v >= 0.5;
    case Placement::kLeft: return u < 0.5;
    case Placement::kRight: return u >= 0.5;
    case Placement::kBand: return v >= 0.3 && v < 0.7;
  }
  return true;
}

// Fills the pixels of `region` (CV_8U mask) with the instance's pattern and
// shading; regions outside keep their value.
void paint_region(cv::Mat& bgr, const cv::Mat& region, const Appearance& a, Shape shape, bool flat,
                  const cv::Rect& extent) {
  PatternField field{a, {}};
  if (a.pattern == Pattern::kBlotches) {
    cv::Mat small(6, 6, CV_32F);
    cv::RNG rng(a.texture_seed);
    rng.fill(small, cv::RNG::UNIFORM, 0.0, 1.0);
    cv::resize(small, field.blotch, bgr.size(), 0, 0, cv::INTER_CUBIC);
  }
  for (int y = 0; y < bgr.rows; ++y) {
    const uint8_t* m = region.ptr<uint8_t>(y);
    cv::Vec3b* px = bgr.ptr<cv::Vec3b>(y);
    for (int x = 0; x < bgr.cols; ++x) {
      if (!m[x]) continue;
      const double u = (x - extent.x) / std::max(1.0, static_cast<double>(extent.width));
      const double v = (y - extent.y) / std::max(1.0, static_cast<double>(extent.height));
      const cv::Vec3b c = in_placement(a.placement, u, v) ? lerp(a.c1, a.c2, field(x, y)) : a.c1;
      const double s = flat ? 1.0 : shade(shape, u, v);
      for (int k = 0; k < 3; ++k) px[x][k] = cv::saturate_cast<uint8_t>(c[k] * s);
    }
  }
  if (!a.marks.empty()) draw_marks(bgr, region, a, extent);
}

int canvas_width(Shape s) {
  switch (s) {
    case Shape::kBottle: return kCanvasH * 45 / 100;
    case Shape::kMug: return kCanvasH * 95 / 100;
    case Shape::kBall: return kCanvasH;
    case Shape::kBook: return kCanvasH * 72 / 100;
    case Shape::kClock: return kCanvasH * 90 / 100;
    case Shape::kPhone: return kCanvasH * 50 / 100;
    case Shape::kCone: return kCanvasH * 80 / 100;
  }
  return kCanvasH;
}

cv::Scalar sc(const cv::Vec3b& c) { return cv::Scalar(c[0], c[1], c[2]); }

}  // namespace

Appearance instance_appearance(uint64_t seed, int cls, int instance) {
  Generator g(mix_seed(mix_seed(seed, 0xA11CEull + static_cast<uint64_t>(cls)), static_cast<uint64_t>(instance)));
  Appearance a;
  // Hues spread by the golden angle over instance ids, so neighbouring ids
  // (e.g. the 3 personal instances of a class) get clearly different colours.
  const double h1 = std::fmod(instance * 137.508 + g.uniform(0, 40) + cls * 23.0, 360.0);
  const double h2 = std::fmod(h1 + g.uniform(90, 270), 360.0);
  a.c1 = hsv_colour(h1, g.uniform(0.45, 1.0), g.uniform(0.55, 1.0));
  a.c2 = hsv_colour(h2, g.uniform(0.2, 1.0), g.uniform(0.25, 1.0));
  a.c3 = hsv_colour(g.uniform(0, 360), g.uniform(0.0, 0.8), g.uniform(0.15, 0.95));
  const int base = static_cast<int>(g.randint(kNumPatterns));
  a.pattern = static_cast<Pattern>((base + instance) % kNumPatterns);
  a.period = g.uniform(7, 22);
  a.angle = g.uniform(0, M_PI);
  a.texture_seed = g.next_u64();
  return a;
}

ObjectImage render_object(const SynthClass& cls, const Appearance& a, bool flat) {
  const int H = kCanvasH, W = canvas_width(cls.shape);
  ObjectImage o;
  o.bgr = cv::Mat(H, W, CV_8UC3, cv::Scalar(0, 0, 0));
  o.mask = cv::Mat::zeros(H, W, CV_8U);
  cv::Mat body = cv::Mat::zeros(H, W, CV_8U);  // the part carrying the pattern
  const auto L = cv::LINE_AA;
  const cv::Scalar white(255);
  auto light = [&](double f) { return lerp(a.c3, cv::Vec3b(235, 235, 235), f); };
  switch (cls.shape) {
    case Shape::kBottle: {
      const int neck0 = W * 32 / 100, neck1 = W * 68 / 100;
      cv::rectangle(body, cv::Rect(0, H * 36 / 100, W, H * 64 / 100), white, cv::FILLED);
      cv::ellipse(body, cv::Point(W / 2, H * 37 / 100), cv::Size(W / 2, H * 12 / 100), 0, 180, 360, white, cv::FILLED, L);
      cv::rectangle(body, cv::Rect(neck0, H * 11 / 100, neck1 - neck0, H * 20 / 100), white, cv::FILLED);
      body.copyTo(o.mask);
      cv::rectangle(o.mask, cv::Rect(neck0 - 2, 0, neck1 - neck0 + 4, H * 12 / 100), white, cv::FILLED);
      paint_region(o.bgr, body, a, cls.shape, flat, cv::Rect(0, 0, W, H));
      cv::rectangle(o.bgr, cv::Rect(neck0 - 2, 0, neck1 - neck0 + 4, H * 12 / 100), sc(a.c3), cv::FILLED);
      cv::rectangle(o.bgr, cv::Rect(0, H * 58 / 100, W, H * 16 / 100), sc(light(0.5)), cv::FILLED);  // label band
      break;
    }
    case Shape::kMug: {
      const int bw = W * 74 / 100;
      cv::rectangle(body, cv::Rect(0, H * 8 / 100, bw, H * 88 / 100), white, cv::FILLED);
      cv::ellipse(body, cv::Point(bw / 2, H * 95 / 100), cv::Size(bw / 2, H * 5 / 100), 0, 0, 180, white, cv::FILLED, L);
      body.copyTo(o.mask);
      const cv::Point hc(bw, H * 48 / 100);
      cv::ellipse(o.mask, hc, cv::Size(W - bw - 2, H * 26 / 100), 0, -90, 90, white, H / 14, L);
      paint_region(o.bgr, body, a, cls.shape, flat, cv::Rect(0, 0, bw, H));
      cv::ellipse(o.bgr, hc, cv::Size(W - bw - 2, H * 26 / 100), 0, -90, 90, sc(a.c1), H / 14, L);
      cv::ellipse(o.bgr, cv::Point(bw / 2, H * 8 / 100), cv::Size(bw / 2 - 2, H * 6 / 100), 0, 0, 360, sc(light(0.2)), cv::FILLED, L);
      cv::ellipse(o.mask, cv::Point(bw / 2, H * 8 / 100), cv::Size(bw / 2 - 2, H * 6 / 100), 0, 0, 360, white, cv::FILLED, L);
      break;
    }
    case Shape::kBall: {
      cv::circle(body, cv::Point(W / 2, H / 2), H / 2 - 1, white, cv::FILLED, L);
      body.copyTo(o.mask);
      paint_region(o.bgr, body, a, cls.shape, flat, cv::Rect(0, 0, W, H));
      // Two seam curves, as on a tennis ball.
      cv::ellipse(o.bgr, cv::Point(-H / 6, H / 2), cv::Size(H / 2, H / 2), 0, -60, 60, sc(light(0.7)), H / 40 + 1, L);
      cv::ellipse(o.bgr, cv::Point(W + H / 6, H / 2), cv::Size(H / 2, H / 2), 0, 120, 240, sc(light(0.7)), H / 40 + 1, L);
      break;
    }
    case Shape::kBook: {
      cv::rectangle(body, cv::Rect(0, 0, W, H), white, cv::FILLED);
      body.copyTo(o.mask);
      paint_region(o.bgr, body, a, cls.shape, flat, cv::Rect(0, 0, W, H));
      cv::rectangle(o.bgr, cv::Rect(0, 0, W * 14 / 100, H), sc(a.c3), cv::FILLED);  // spine
      cv::rectangle(o.bgr, cv::Rect(W - W / 14, 2, W / 14, H - 4), cv::Scalar(210, 232, 240), cv::FILLED);  // pages
      for (int y = 6; y < H - 4; y += 6)
        cv::line(o.bgr, cv::Point(W - W / 14, y), cv::Point(W - 1, y), cv::Scalar(170, 190, 200), 1);
      cv::rectangle(o.bgr, cv::Rect(W * 30 / 100, H * 15 / 100, W * 50 / 100, H * 14 / 100), sc(light(0.6)), cv::FILLED);
      break;
    }
    case Shape::kClock: {
      const cv::Point c(W / 2, H * 54 / 100);
      const int r = W * 44 / 100;
      cv::circle(body, c, r, white, cv::FILLED, L);
      body.copyTo(o.mask);
      for (int side : {-1, 1}) {  // bells and feet
        const cv::Point bell(c.x + side * r * 6 / 10, c.y - r * 9 / 10);
        cv::ellipse(o.mask, bell, cv::Size(r * 38 / 100, r * 30 / 100), side * 30, 180, 360, white, cv::FILLED, L);
        cv::line(o.mask, cv::Point(c.x + side * r / 2, c.y + r * 8 / 10), cv::Point(c.x + side * r * 8 / 10, H - 2), white, H / 24, L);
      }
      o.bgr.setTo(sc(a.c3), o.mask);
      paint_region(o.bgr, body, a, cls.shape, flat, cv::Rect(c.x - r, c.y - r, 2 * r, 2 * r));
      cv::circle(o.bgr, c, r * 78 / 100, cv::Scalar(238, 240, 242), cv::FILLED, L);  // face
      for (int k = 0; k < 12; ++k) {
        const double t = k * M_PI / 6;
        cv::line(o.bgr, c + cv::Point(static_cast<int>(r * 0.62 * std::cos(t)), static_cast<int>(r * 0.62 * std::sin(t))),
                 c + cv::Point(static_cast<int>(r * 0.72 * std::cos(t)), static_cast<int>(r * 0.72 * std::sin(t))),
                 cv::Scalar(40, 40, 40), 2, L);
      }
      cv::line(o.bgr, c, c + cv::Point(0, -r * 55 / 100), cv::Scalar(30, 30, 30), 3, L);
      cv::line(o.bgr, c, c + cv::Point(r * 40 / 100, r * 10 / 100), cv::Scalar(30, 30, 30), 3, L);
      break;
    }
    case Shape::kPhone: {
      const int rad = W / 6;
      cv::rectangle(body, cv::Rect(rad, 0, W - 2 * rad, H), white, cv::FILLED);
      cv::rectangle(body, cv::Rect(0, rad, W, H - 2 * rad), white, cv::FILLED);
      for (const cv::Point p : {cv::Point(rad, rad), cv::Point(W - rad - 1, rad), cv::Point(rad, H - rad - 1),
                                cv::Point(W - rad - 1, H - rad - 1)})
        cv::circle(body, p, rad, white, cv::FILLED, L);
      body.copyTo(o.mask);
      paint_region(o.bgr, body, a, cls.shape, flat, cv::Rect(0, 0, W, H));
      const cv::Vec3b screen = lerp(cv::Vec3b(25, 20, 20), a.c3, 0.25);
      cv::rectangle(o.bgr, cv::Rect(W / 10, H / 10, W - W / 5, H * 76 / 100), sc(screen), cv::FILLED);
      cv::circle(o.bgr, cv::Point(W / 2, H * 93 / 100), W / 14 + 1, sc(light(0.3)), cv::FILLED, L);
      cv::circle(o.bgr, cv::Point(W / 2, H * 5 / 100), 2, cv::Scalar(10, 10, 10), cv::FILLED, L);
      break;
    }
    case Shape::kCone: {
      const std::vector<cv::Point> tri = {{W / 2, 0}, {W * 88 / 100, H * 88 / 100}, {W * 12 / 100, H * 88 / 100}};
      cv::fillConvexPoly(body, tri, white, L);
      body.copyTo(o.mask);
      cv::rectangle(o.mask, cv::Rect(0, H * 88 / 100, W, H * 12 / 100), white, cv::FILLED);
      Appearance orange = a;  // a cone is always orange with white bands
      orange.c1 = cv::Vec3b(0, 110, 255);
      orange.pattern = Pattern::kSolid;
      orange.marks.clear();
      paint_region(o.bgr, body, orange, cls.shape, flat, cv::Rect(0, 0, W, H));
      for (int band : {30, 58}) {
        cv::Mat stripe = cv::Mat::zeros(H, W, CV_8U);
        cv::rectangle(stripe, cv::Rect(0, H * band / 100, W, H / 10), white, cv::FILLED);
        o.bgr.setTo(cv::Scalar(240, 240, 240), stripe & body);
      }
      cv::rectangle(o.bgr, cv::Rect(0, H * 88 / 100, W, H * 12 / 100), cv::Scalar(20, 60, 150), cv::FILLED);
      break;
    }
  }
  o.bgr.setTo(cv::Scalar(0, 0, 0), o.mask == 0);
  return o;
}

}  // namespace auxft::datasets::synth
