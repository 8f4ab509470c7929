// POST /api/enroll: a box on an image the server has (image_id from detect)
// or one uploaded with it (multipart: file `image`, text fields box, name,
// coarse) -> the instance, added to the store atomically (docs/serve.md).
#include <chrono>
#include <cmath>
#include <nlohmann/json.hpp>
#include <optional>

#include "personalize/enroll_boxes.h"
#include "serve/json_errors.h"
#include "serve/names.h"
#include "serve/routes.h"
#include "util/parse.h"

namespace auxft::serve {
namespace {

using nlohmann::json;
namespace pz = personalize;

struct EnrollRequest {
  cv::Mat image;
  pz::PixelBox box;
  std::string name;
  std::optional<std::string> coarse;  // a class name or id, as text
};

// Far outside any image this server accepts, small enough for float arithmetic.
constexpr double kMaxCoordinate = 1e6;

pz::PixelBox box_from(const std::vector<double>& v, const std::string& shown) {
  if (v.size() != 4) throw ApiError(400, "box: expected 4 numbers x0,y0,x1,y1, got " + shown);
  for (double c : v)
    if (!std::isfinite(c) || std::fabs(c) > kMaxCoordinate)
      throw ApiError(400, "box: " + shown + " has a coordinate outside [-1e6, 1e6]");
  if (!(v[2] > v[0] && v[3] > v[1])) throw ApiError(400, "box: " + shown + " is empty (need x1 > x0 and y1 > y0)");
  return {static_cast<float>(v[0]), static_cast<float>(v[1]), static_cast<float>(v[2]), static_cast<float>(v[3])};
}

pz::PixelBox box_from_text(const std::string& text) {
  std::vector<double> v;
  size_t start = 0;
  while (v.size() < 5) {
    const size_t comma = text.find(',', start);
    const std::string part = text.substr(start, comma == std::string::npos ? std::string::npos : comma - start);
    try {
      v.push_back(util::parse_double(part, "box"));
    } catch (const std::exception&) {
      throw ApiError(400, "box: '" + text.substr(0, 80) + "' is not x0,y0,x1,y1 (numbers)");
    }
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return box_from(v, "'" + text.substr(0, 80) + "'");
}

EnrollRequest from_json(ServerContext& ctx, const httplib::Request& req) {
  const json j = json::parse(req.body, nullptr, false);
  if (j.is_discarded() || !j.is_object()) throw ApiError(400, "body: not a JSON object (expected {\"image_id\", \"box\", \"name\"})");
  EnrollRequest r;
  if (!j.contains("image_id") || !j["image_id"].is_string()) throw ApiError(400, "image_id: missing or not a string");
  const std::optional<cv::Mat> img = ctx.images.get(j["image_id"].get<std::string>());
  if (!img)
    throw ApiError(404, "image_id: no such image (the server keeps the last 16 detect uploads; run detect again)");
  r.image = *img;
  if (!j.contains("box") || !j["box"].is_array()) throw ApiError(400, "box: missing or not an array [x0, y0, x1, y1]");
  std::vector<double> v;
  for (const json& c : j["box"]) {
    if (!c.is_number()) throw ApiError(400, "box: " + j["box"].dump() + " holds a non-number");
    v.push_back(c.get<double>());
  }
  r.box = box_from(v, j["box"].dump(-1, ' ', false, json::error_handler_t::replace).substr(0, 80));
  if (!j.contains("name") || !j["name"].is_string()) throw ApiError(400, "name: missing or not a string");
  r.name = j["name"].get<std::string>();
  if (j.contains("coarse") && !j["coarse"].is_null()) {
    const json& c = j["coarse"];
    if (c.is_number_integer()) r.coarse = std::to_string(c.get<int64_t>());
    else if (c.is_string()) r.coarse = c.get<std::string>();
    else throw ApiError(400, "coarse: expected a class name or id");
  }
  return r;
}

std::string text_field(const httplib::Request& req, const char* key) {
  if (!req.has_file(key)) throw ApiError(400, std::string(key) + ": the multipart form has no field '" + key + "'");
  return req.get_file_value(key).content;
}

EnrollRequest from_form(ServerContext& ctx, const httplib::Request& req) {
  EnrollRequest r;
  double decode_ms = 0;
  r.image = uploaded_image(ctx, req, decode_ms);
  r.box = box_from_text(text_field(req, "box"));
  r.name = text_field(req, "name");
  if (req.has_file("coarse") && !req.get_file_value("coarse").content.empty()) r.coarse = text_field(req, "coarse");
  return r;
}

std::optional<int> coarse_class(const std::optional<std::string>& text, const std::vector<std::string>& names) {
  if (!text) return std::nullopt;
  try {
    return pz::parse_coarse(*text, names);
  } catch (const std::invalid_argument& e) {
    std::string why = e.what();
    if (why.rfind("--coarse ", 0) == 0) why.erase(0, 9);
    throw ApiError(400, "coarse: " + why);
  }
}

}  // namespace

void add_enroll_routes(httplib::Server& svr, ServerContext& ctx) {
  svr.Post("/api/enroll", guarded([&ctx](const httplib::Request& req, httplib::Response& res) {
    const auto t0 = std::chrono::steady_clock::now();
    require_token(ctx, req);
    const EnrollRequest r = req.is_multipart_form_data() ? from_form(ctx, req) : from_json(ctx, req);
    check_name(r.name, "name");
    const std::optional<int> coarse = coarse_class(r.coarse, ctx.engine.model().names());
    EnrollTiming t;
    const pz::StoreInstance s = ctx.engine.enroll(r.image, r.box, r.name, coarse, t);
    const double total = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    send_json(res, 200,
              {{"instance",
                {{"name", s.name}, {"fine", s.fine}, {"coarse", s.coarse}, {"coarse_name", s.coarse_name}, {"count", s.count}}},
               {"timing_ms", {{"features", t.features}, {"store", t.store}, {"total", total}}}});
  }));
}

}  // namespace auxft::serve
