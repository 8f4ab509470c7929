// POST /api/detect[?conf=0.25&iou=0.7&coarse=1]: an image (raw body or the
// multipart file `image`) -> personal detections, boxes in the image's pixels
// (docs/serve.md). The decoded image is kept by image_id for enroll.
#include <chrono>
#include <cmath>
#include <nlohmann/json.hpp>

#include "serve/json_errors.h"
#include "serve/routes.h"
#include "util/parse.h"

namespace auxft::serve {
namespace {

using nlohmann::json;

// A threshold from the query (?conf=...) in [0, 1], else the default.
float threshold(const httplib::Request& req, const std::string& key, float fallback) {
  if (!req.has_param(key.c_str())) return fallback;
  const std::string text = req.get_param_value(key.c_str());
  double v = 0;
  try {
    v = util::parse_double(text, key);
  } catch (const std::exception&) {
    throw ApiError(400, key + ": '" + text.substr(0, 40) + "' is not a number");
  }
  if (!(v >= 0 && v <= 1)) throw ApiError(400, key + ": " + text.substr(0, 40) + " is out of range: must be in [0, 1]");
  return static_cast<float>(v);
}

bool flag(const httplib::Request& req, const std::string& key) {
  if (!req.has_param(key.c_str())) return false;
  const std::string v = req.get_param_value(key.c_str());
  if (v == "1" || v == "true") return true;
  if (v == "0" || v == "false" || v.empty()) return false;
  throw ApiError(400, key + ": '" + v.substr(0, 40) + "' is not 0, 1, true or false");
}

json detection_json(const personalize::PersonalDetection& d, const std::vector<std::string>& names) {
  const nn::Detection& b = d.det;
  json j = {{"box", {b.x1, b.y1, b.x2, b.y2}},
            {"coarse", b.cls},
            {"coarse_name", names.at(static_cast<size_t>(b.cls))},
            {"conf", b.conf},
            {"personal", d.personal()},
            {"fallback", d.fallback}};
  j["name"] = d.personal() ? json(d.label) : json(nullptr);
  // The match score exists when the coarse class has enrolled instances.
  j["score"] = d.personal() || d.fallback ? json(d.score) : json(nullptr);
  return j;
}

}  // namespace

void add_detect_routes(httplib::Server& svr, ServerContext& ctx) {
  svr.Post("/api/detect", guarded([&ctx](const httplib::Request& req, httplib::Response& res) {
    const auto t0 = std::chrono::steady_clock::now();
    nn::NmsOptions nms;
    nms.conf = threshold(req, "conf", ctx.opt.conf);
    nms.iou = threshold(req, "iou", ctx.opt.iou);
    const bool coarse = flag(req, "coarse");
    double decode_ms = 0;
    cv::Mat img = uploaded_image(ctx, req, decode_ms);
    DetectTiming t;
    const std::vector<personalize::PersonalDetection> dets = ctx.engine.detect(img, nms, coarse, t);
    json out = {{"width", img.cols}, {"height", img.rows}, {"detections", json::array()}};
    for (const auto& d : dets) out["detections"].push_back(detection_json(d, ctx.engine.model().names()));
    out["image_id"] = ctx.images.put(std::move(img));
    const double total = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    out["timing_ms"] = {{"decode", decode_ms}, {"preprocess", t.preprocess}, {"inference", t.inference},
                        {"nms", t.nms},        {"personalize", t.personalize}, {"total", total}};
    send_json(res, 200, out);
  }));
}

}  // namespace auxft::serve
