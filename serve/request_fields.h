// What the API's requests carry, read from a parsed httplib::Request or its
// body, without a socket or a model (serve/api_enroll.cpp, api_instances.cpp
// and uploaded_image use these; fuzz/fuzz_serve_request.cpp fuzzes them).
// cpp-httplib parses the HTTP framing and the multipart form; everything here
// works on what it hands over. Every rejection is an ApiError (400, or 413
// for an image over the pixel limit) naming the field.
#pragma once

#include <httplib.h>

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "personalize/enroll_boxes.h"

namespace auxft::serve {

// The fields of POST /api/enroll; the image itself comes separately (the
// detect upload named by image_id, or the form's `image` file).
struct EnrollFields {
  std::string image_id;  // JSON body only
  personalize::PixelBox box;
  std::string name;  // not yet checked against the name rule (check_name)
  std::optional<std::string> coarse;  // a class name or id, as text
};

// {"image_id": "...", "box": [x0, y0, x1, y1], "name": "...", "coarse": id|name|null}.
EnrollFields enroll_fields_from_json(const std::string& body);

// The multipart form's text fields box ("x0,y0,x1,y1"), name and coarse.
EnrollFields enroll_fields_from_form(const httplib::Request& req);

// The optional coarse class of an enrolment -> its id among the model's names.
std::optional<int> coarse_class(const std::optional<std::string>& text, const std::vector<std::string>& names);

// The "to" of POST /api/instances/{name}/rename's body {"to": "new name"}.
std::string rename_target_from_json(const std::string& body);

// The uploaded image: the multipart field `image`, else the raw body, decoded
// within max_pixels (serve/upload_image.h).
cv::Mat image_from_request(const httplib::Request& req, int64_t max_pixels);

}  // namespace auxft::serve
