// Request fields of the enroll, rename and upload routes (see request_fields.h).
#include "serve/request_fields.h"

#include <cmath>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "serve/json_errors.h"
#include "serve/upload_image.h"
#include "util/parse.h"

namespace auxft::serve {
namespace {

using nlohmann::json;
namespace pz = personalize;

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

std::string text_field(const httplib::Request& req, const char* key) {
  if (!req.has_file(key)) throw ApiError(400, std::string(key) + ": the multipart form has no field '" + key + "'");
  return req.get_file_value(key).content;
}

}  // namespace

EnrollFields enroll_fields_from_json(const std::string& body) {
  const json j = json::parse(body, nullptr, false);
  if (j.is_discarded() || !j.is_object()) throw ApiError(400, "body: not a JSON object (expected {\"image_id\", \"box\", \"name\"})");
  EnrollFields r;
  if (!j.contains("image_id") || !j["image_id"].is_string()) throw ApiError(400, "image_id: missing or not a string");
  r.image_id = j["image_id"].get<std::string>();
  if (!j.contains("box") || !j["box"].is_array()) throw ApiError(400, "box: missing or not an array [x0, y0, x1, y1]");
  const std::string shown_box = j["box"].dump(-1, ' ', false, json::error_handler_t::replace).substr(0, 80);
  std::vector<double> v;
  for (const json& c : j["box"]) {
    if (!c.is_number()) throw ApiError(400, "box: " + shown_box + " holds a non-number");
    v.push_back(c.get<double>());
  }
  r.box = box_from(v, shown_box);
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

EnrollFields enroll_fields_from_form(const httplib::Request& req) {
  EnrollFields r;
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

std::string rename_target_from_json(const std::string& body) {
  const json j = json::parse(body, nullptr, false);
  if (j.is_discarded() || !j.is_object() || !j.contains("to") || !j["to"].is_string())
    throw ApiError(400, "body: expected a JSON object {\"to\": \"new name\"}");
  return j["to"].get<std::string>();
}

cv::Mat image_from_request(const httplib::Request& req, int64_t max_pixels) {
  if (!req.is_multipart_form_data()) return decode_upload(req.body, max_pixels);
  if (!req.has_file("image")) throw ApiError(400, "image: the multipart form has no file field 'image'");
  return decode_upload(req.get_file_value("image").content, max_pixels);
}

}  // namespace auxft::serve
