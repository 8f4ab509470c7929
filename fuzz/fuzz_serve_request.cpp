// Fuzz target: what `auxft serve` does with a request's contents, without a
// socket (serve/request_fields.h, upload_image.h, names.h). cpp-httplib parses
// the HTTP framing and the multipart form; this target hands our code what it
// would hand over. The first byte picks the route, the rest is the payload:
//   0: a raw image body (POST /api/detect)      -> image_from_request
//   1: a multipart form, NUL-separated "field NUL content NUL field ..."
//                                                -> image_from_request, enroll_fields_from_form
//   2: an enroll JSON body                       -> enroll_fields_from_json, check_name, coarse_class
//   3: a rename JSON body                        -> rename_target_from_json, check_name
//   4: an instance name                          -> name_problem, check_name
// Properties: every rejection is an ApiError 400 or 413 whose message starts
// with the field it names; a decoded image is 8-bit BGR, within the pixel
// limit and of the size its header claims (else the limit was checked on
// the wrong numbers); a name is accepted exactly when an independent reading
// of the rule (names.h) accepts it.
#include <httplib.h>

#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <vector>

#include "fuzz/fuzz_support.h"
#include "serve/json_errors.h"
#include "serve/names.h"
#include "serve/request_fields.h"
#include "serve/upload_image.h"

namespace sv = auxft::serve;

namespace {

constexpr int64_t kMaxPixels = 1 << 16;  // small: decoding stays cheap, the 413 path stays reachable
const std::vector<std::string> kClassNames = {"person", "car", "cat"};

[[noreturn]] void fail(const std::string& what) { throw std::logic_error("serve_request: " + what); }

// Runs f; an ApiError must be 400/413 and name one of the request's fields.
template <class F>
bool answered(F&& f) {
  try {
    f();
    return true;
  } catch (const sv::ApiError& e) {
    const std::string m = e.what();
    if (e.status != 400 && e.status != 413) fail("status " + std::to_string(e.status) + " for: " + m);
    if (e.status == 413 && m.rfind("image: ", 0) != 0) fail("413 not about the image: " + m);
    for (const char* field : {"image: ", "box: ", "name: ", "to: ", "body: ", "image_id: ", "coarse: "})
      if (m.rfind(field, 0) == 0) return false;
    fail("the message names no field: " + m);
  }
}

// The rule of names.h read independently: bytes, not code points, and
// nlohmann's UTF-8 validation instead of names.cpp's decoder.
bool name_ok_independently(std::string_view n) {
  if (n.empty() || n.size() > sv::kMaxNameBytes || n.front() == ' ' || n.back() == ' ') return false;
  for (size_t i = 0; i < n.size(); ++i) {
    const auto c = static_cast<unsigned char>(n[i]);
    if (c < 0x20 || c == 0x7F || c == '/' || c == '\\') return false;
    // U+0080..U+009F (C1 controls) are C2 80..C2 9F in UTF-8
    if (c == 0xC2 && i + 1 < n.size() && static_cast<unsigned char>(n[i + 1]) <= 0x9F) return false;
  }
  try {
    (void)nlohmann::json(std::string(n)).dump();  // strict: throws on ill-formed UTF-8
  } catch (const nlohmann::json::type_error&) {
    return false;
  }
  return true;
}

void check_name_rule(std::string_view name, const char* field) {
  const bool ok = sv::name_problem(name).empty();
  if (ok != name_ok_independently(name)) fail(std::string("name rule disagrees on a ") + std::to_string(name.size()) + "-byte name");
  const bool passed = answered([&] { sv::check_name(name, field); });
  if (passed != ok) fail("check_name and name_problem disagree");
}

void check_image(const httplib::Request& req, std::string_view bytes) {
  cv::Mat img;
  if (!answered([&] { img = sv::image_from_request(req, kMaxPixels); })) return;
  if (img.empty() || img.type() != CV_8UC3) fail("decoded image is empty or not 8-bit BGR");
  if (static_cast<int64_t>(img.rows) * img.cols > kMaxPixels) fail("decoded image over the pixel limit");
  const auto size = sv::read_image_size(bytes);
  if (!size) fail("decoded an image whose header read_image_size refuses");
  const bool same = size->width == img.cols && size->height == img.rows;
  const bool rotated = size->width == img.rows && size->height == img.cols;  // EXIF orientation
  if (!same && !rotated)
    fail("header says " + std::to_string(size->width) + "x" + std::to_string(size->height) + ", decoded " +
         std::to_string(img.cols) + "x" + std::to_string(img.rows));
}

void check_box(const auxft::personalize::PixelBox& b) {
  if (!(b.x1 > b.x0 && b.y1 > b.y0)) fail("accepted an empty box");
}

void raw_body(const std::string& payload) {
  httplib::Request req;
  req.body = payload;
  req.set_header("Content-Type", "application/octet-stream");
  check_image(req, payload);
}

void multipart_form(const std::string& payload) {
  httplib::Request req;
  req.set_header("Content-Type", "multipart/form-data; boundary=fuzz");
  size_t start = 0;
  while (start <= payload.size()) {
    const size_t key_end = payload.find('\0', start);
    if (key_end == std::string::npos) break;
    size_t content_end = payload.find('\0', key_end + 1);
    if (content_end == std::string::npos) content_end = payload.size();
    httplib::MultipartFormData part;
    part.name = payload.substr(start, key_end - start);
    part.content = payload.substr(key_end + 1, content_end - key_end - 1);
    req.files.emplace(part.name, part);
    start = content_end + 1;
  }
  if (req.has_file("image")) check_image(req, req.get_file_value("image").content);
  else answered([&] { sv::image_from_request(req, kMaxPixels); });
  sv::EnrollFields f;
  if (!answered([&] { f = sv::enroll_fields_from_form(req); })) return;
  check_box(f.box);
  check_name_rule(f.name, "name");
  answered([&] { sv::coarse_class(f.coarse, kClassNames); });
}

void enroll_json(const std::string& payload) {
  sv::EnrollFields f;
  if (!answered([&] { f = sv::enroll_fields_from_json(payload); })) return;
  check_box(f.box);
  check_name_rule(f.name, "name");
  std::optional<int> coarse;
  if (answered([&] { coarse = sv::coarse_class(f.coarse, kClassNames); }) && coarse &&
      (*coarse < 0 || *coarse >= static_cast<int>(kClassNames.size())))
    fail("coarse class out of range");
}

void rename_json(const std::string& payload) {
  std::string to;
  if (answered([&] { to = sv::rename_target_from_json(payload); })) check_name_rule(to, "to");
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  const std::string payload(auxft::fuzz::as_view(data + 1, size - 1));
  switch (data[0] % 5) {
    case 0: raw_body(payload); break;
    case 1: multipart_form(payload); break;
    case 2: enroll_json(payload); break;
    case 3: rename_json(payload); break;
    default: check_name_rule(payload, "name"); break;
  }
  return 0;
}
