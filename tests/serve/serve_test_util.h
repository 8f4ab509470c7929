// Fixtures shared by the serve API tests: a tiny model, a test picture as
// PNG bytes, JSON helpers and a started server.
#pragma once

#include <gtest/gtest.h>

#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "tests/serve/serve_process.h"
#include "tests/support/temp_dirs.h"
#include "tests/support/tiny_models.h"

namespace auxft::testing {

namespace fs = std::filesystem;
using nlohmann::json;

// 64x48 with a red block: many "cat" detections from the tiny model.
inline cv::Mat serve_picture() {
  cv::Mat img(48, 64, CV_8UC3, cv::Scalar(40, 90, 160));
  img(cv::Rect(30, 10, 28, 30)).setTo(cv::Scalar(0, 0, 255));
  return img;
}

inline std::string png_bytes(const cv::Mat& img) {
  std::vector<uchar> buf;
  cv::imencode(".png", img, buf);
  return std::string(buf.begin(), buf.end());
}

inline json body_json(const httplib::Result& r) {
  if (!r) return json();
  return json::parse(r->body, nullptr, false);
}

// A server on a fresh folder with the tiny model (features last, imgsz 64).
struct ServeFixture {
  fs::path dir, model, store;
  std::unique_ptr<ServeProcess> server;

  explicit ServeFixture(const std::string& name, std::vector<std::string> extra = {}) {
    dir = fresh_process_temp_dir("auxft_serve_" + name);
    model = write_tiny_detector(dir);
    store = dir / "store.json";
    extra.insert(extra.begin(), {"--imgsz", "64", "--features", "last"});
    server = std::make_unique<ServeProcess>(model, store, extra, dir);
  }
  httplib::Client client() const { return server->client(); }

  // POST /api/detect with the picture; the parsed answer (status 200 asserted by the caller).
  httplib::Result detect(const std::string& bytes, const std::string& query = "") const {
    return client().Post(("/api/detect" + query).c_str(), bytes, "image/png");
  }
  httplib::Result enroll(const json& body, const httplib::Headers& headers = {}) const {
    return client().Post("/api/enroll", headers, body.dump(), "application/json");
  }
};

}  // namespace auxft::testing
