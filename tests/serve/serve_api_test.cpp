// issue 16 item 1: the JSON API of `auxft serve` against the running binary
// on 127.0.0.1: health and model, the page and nothing else, detect equal to
// `auxft detect`, enroll then detect shows the personal name (and the store
// file holds it), instances list / rename / delete, a clean stop on SIGTERM.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <sstream>

#include "personalize/store.h"
#include "tests/apps/cli_run.h"
#include "tests/serve/serve_test_util.h"

namespace {

using namespace auxft::testing;
namespace pz = auxft::personalize;

TEST(ServeApi, HealthAndModelDescribeTheServer) {
  ServeFixture f("health");
  EXPECT_NE(f.server->start_output().find("(loopback only)"), std::string::npos) << f.server->start_output();
  EXPECT_NE(f.server->start_output().find("store: " + f.store.string() + " (0 instances)"), std::string::npos);
  const auto h = f.client().Get("/api/health");
  ASSERT_TRUE(h);
  EXPECT_EQ(h->status, 200);
  EXPECT_EQ(h->get_header_value("Content-Type"), "application/json");
  const json hj = body_json(h);
  EXPECT_EQ(hj["status"], "ok");
  EXPECT_EQ(hj["instances"], 0);
  EXPECT_GE(hj["uptime_s"].get<double>(), 0.0);
  const json m = body_json(f.client().Get("/api/model"));
  EXPECT_EQ(m["model"], "model.safetensors");  // the file name only, never the path
  EXPECT_EQ(m["nc"], 2);
  EXPECT_EQ(m["classes"], json({"cat", "dog"}));
  EXPECT_EQ(m["imgsz"], 64);
  EXPECT_EQ(m["strides"], json({8, 16, 32}));
  EXPECT_EQ(m["features"], "last");
  EXPECT_EQ(m["feature_dim"], 256);  // P5 of yolov8n
  EXPECT_EQ(m["token_required"], false);
  EXPECT_EQ(m["max_upload_bytes"], 16 << 20);
  EXPECT_EQ(m["max_pixels"], 40000000);
}

TEST(ServeApi, ServesThePageAndNoFiles) {
  ServeFixture f("page");
  const auto page = f.client().Get("/");
  ASSERT_TRUE(page);
  EXPECT_EQ(page->status, 200);
  EXPECT_EQ(page->get_header_value("Content-Type").rfind("text/html", 0), 0u);
  EXPECT_NE(page->body.find("<html"), std::string::npos);
  for (const char* path : {"/app.js", "/app.css"}) {
    const auto r = f.client().Get(path);
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 200) << path;
    EXPECT_FALSE(r->body.empty()) << path;
  }
  // No listing and no file is ever read for a request path.
  for (const char* path : {"/etc/passwd", "/../../../etc/passwd", "/%2e%2e/%2e%2e/etc/passwd", "/serve/page/app.js",
                           "/index.html/", "/api", "/api/nothing", "/model.safetensors", "/store.json"}) {
    const auto r = f.client().Get(path);
    ASSERT_TRUE(r) << path;
    EXPECT_TRUE(r->status == 404 || r->status == 400) << path << ": " << r->status;
    EXPECT_TRUE(body_json(r).contains("error")) << path << ": " << r->body;
    EXPECT_EQ(r->body.find("root:"), std::string::npos) << path;
  }
  const auto wrong = f.client().Get("/api/detect");
  ASSERT_TRUE(wrong);
  EXPECT_EQ(wrong->status, 405);
  EXPECT_EQ(wrong->get_header_value("Allow"), "POST");
}

// `auxft detect` on the same file: labels/<stem>.txt rows "cls cx cy w h conf" (normalised).
std::vector<std::vector<double>> detect_cli_rows(const ServeFixture& f, const fs::path& image) {
  const CliRun r = run_cli({"detect", "--weights", f.model.string(), "--source", image.string(), "--imgsz", "64",
                            "--conf", "0.25", "--iou", "0.7", "--out", (f.dir / "det").string(), "--threads", "1"},
                           f.dir);
  EXPECT_EQ(r.code, 0) << r.output;
  std::ifstream in(f.dir / "det" / "labels" / (image.stem().string() + ".txt"));
  std::vector<std::vector<double>> rows;
  for (std::string line; std::getline(in, line);) {
    std::istringstream s(line);
    std::vector<double> row(6);
    for (double& v : row) s >> v;
    rows.push_back(row);
  }
  return rows;
}

TEST(ServeApi, DetectReturnsTheBoxesOfAuxftDetectInImagePixels) {
  ServeFixture f("detect");
  const cv::Mat img = serve_picture();
  const fs::path file = f.dir / "picture.png";
  cv::imwrite(file.string(), img);
  std::ifstream in(file, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), {});
  const auto r = f.detect(bytes, "?conf=0.25&iou=0.7");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 200) << r->body;
  const json j = body_json(r);
  EXPECT_EQ(j["width"], 64);
  EXPECT_EQ(j["height"], 48);
  EXPECT_EQ(j["image_id"].get<std::string>().size(), 16u);
  for (const char* k : {"decode", "preprocess", "inference", "nms", "personalize", "total"})
    EXPECT_GE(j["timing_ms"][k].get<double>(), 0.0) << k;
  const auto rows = detect_cli_rows(f, file);
  ASSERT_GT(rows.size(), 1u);  // the tiny model finds many cats
  ASSERT_EQ(j["detections"].size(), rows.size());
  for (size_t i = 0; i < rows.size(); ++i) {
    const json& d = j["detections"][i];
    const std::vector<double> b = d["box"].get<std::vector<double>>();
    EXPECT_EQ(d["coarse"], static_cast<int>(rows[i][0]));
    EXPECT_EQ(d["coarse_name"], "cat");
    EXPECT_NEAR((b[0] + b[2]) / 2 / 64, rows[i][1], 1e-5) << i;
    EXPECT_NEAR((b[1] + b[3]) / 2 / 48, rows[i][2], 1e-5) << i;
    EXPECT_NEAR((b[2] - b[0]) / 64, rows[i][3], 1e-5) << i;
    EXPECT_NEAR((b[3] - b[1]) / 48, rows[i][4], 1e-5) << i;
    EXPECT_NEAR(d["conf"].get<double>(), rows[i][5], 1e-5) << i;
    EXPECT_EQ(d["personal"], false);
    EXPECT_TRUE(d["name"].is_null());
    EXPECT_TRUE(d["score"].is_null());  // nothing enrolled under "cat"
  }
  // A higher threshold from the query keeps fewer boxes.
  const json high = body_json(f.detect(bytes, "?conf=0.9"));
  EXPECT_LT(high["detections"].size(), rows.size());
}

TEST(ServeApi, EnrollThenDetectShowsThePersonalNameAndTheStoreHasIt) {
  ServeFixture f("enroll");
  const std::string bytes = png_bytes(serve_picture());
  const json d = body_json(f.detect(bytes));
  ASSERT_GT(d["detections"].size(), 0u);
  const json box = d["detections"][0]["box"];
  const auto e = f.enroll({{"image_id", d["image_id"]}, {"box", box}, {"name", "my mug"}});
  ASSERT_TRUE(e);
  ASSERT_EQ(e->status, 200) << e->body;
  const json inst = body_json(e)["instance"];
  EXPECT_EQ(inst["name"], "my mug");
  EXPECT_EQ(inst["fine"], 0);
  EXPECT_EQ(inst["coarse"], 0);  // the detector's class for the box
  EXPECT_EQ(inst["coarse_name"], "cat");
  EXPECT_EQ(inst["count"], 1);
  EXPECT_GE(body_json(e)["timing_ms"]["total"].get<double>(), 0.0);

  const json again = body_json(f.detect(bytes));
  ASSERT_EQ(again["detections"].size(), d["detections"].size());
  const json& first = again["detections"][0];
  EXPECT_EQ(first["personal"], true);
  EXPECT_EQ(first["name"], "my mug");
  ASSERT_TRUE(first["score"].is_number()) << first;  // the match score (cosine similarity)
  EXPECT_GE(first["score"].get<double>(), -1.0001);
  EXPECT_LE(first["score"].get<double>(), 1.0001);
  const pz::PrototypeStore s = pz::PrototypeStore::load(f.store.string());
  ASSERT_EQ(s.instances.size(), 1u);
  EXPECT_EQ(s.instances[0].name, "my mug");
  EXPECT_EQ(s.instances[0].coarse_name, "cat");

  // A second shot of the same name, uploaded with the enrolment (multipart), adds to it.
  httplib::MultipartFormDataItems form = {{"image", bytes, "shot.png", "image/png"},
                                          {"box", "30,10,58,40", "", ""},
                                          {"name", "my mug", "", ""}};
  const auto m = f.client().Post("/api/enroll", form);
  ASSERT_TRUE(m);
  ASSERT_EQ(m->status, 200) << m->body;
  EXPECT_EQ(body_json(m)["instance"]["count"], 2);
  EXPECT_EQ(body_json(f.client().Get("/api/health"))["instances"], 1);
  EXPECT_EQ(pz::PrototypeStore::load(f.store.string()).instances.at(0).count, 2);
}

TEST(ServeApi, InstancesListRenameDelete) {
  ServeFixture f("instances");
  const json d = body_json(f.detect(png_bytes(serve_picture())));
  for (const char* name : {"my mug", "cup two"})
    ASSERT_EQ(f.enroll({{"image_id", d["image_id"]}, {"box", {30, 10, 58, 40}}, {"name", name}, {"coarse", "cat"}})->status, 200);
  const json list = body_json(f.client().Get("/api/instances"))["instances"];
  ASSERT_EQ(list.size(), 2u);
  EXPECT_EQ(list[0]["name"], "my mug");
  EXPECT_EQ(list[1]["fine"], 1);
  EXPECT_FALSE(list[0]["enrolled"].get<std::string>().empty());

  auto rename = [&](const std::string& path, const json& body) {
    return f.client().Post(path.c_str(), body.dump(), "application/json");
  };
  const auto ok = rename("/api/instances/my%20mug/rename", {{"to", "blue mug"}});
  ASSERT_EQ(ok->status, 200) << ok->body;
  EXPECT_EQ(body_json(ok), json({{"renamed", "my mug"}, {"to", "blue mug"}}));
  EXPECT_EQ(rename("/api/instances/nobody/rename", {{"to", "x"}})->status, 404);
  EXPECT_EQ(rename("/api/instances/blue%20mug/rename", {{"to", "cup two"}})->status, 409);
  EXPECT_EQ(rename("/api/instances/blue%20mug/rename", {{"to", "a/b"}})->status, 400);
  EXPECT_EQ(rename("/api/instances/blue%20mug/rename", json::array())->status, 400);

  const auto del = f.client().Delete("/api/instances/cup%20two");
  ASSERT_EQ(del->status, 200) << del->body;
  EXPECT_EQ(body_json(del), json({{"removed", "cup two"}}));
  EXPECT_EQ(f.client().Delete("/api/instances/cup%20two")->status, 404);
  const pz::PrototypeStore s = pz::PrototypeStore::load(f.store.string());
  ASSERT_EQ(s.instances.size(), 1u);
  EXPECT_EQ(s.instances[0].name, "blue mug");
  EXPECT_EQ(s.instances[0].fine, 0);
}

TEST(ServeApi, StopsCleanlyOnSigterm) {
  ServeFixture f("stop");
  ASSERT_EQ(f.client().Get("/api/health")->status, 200);
  EXPECT_EQ(f.server->stop(), 0) << f.server->stderr_text();
}

TEST(ServeApi, RefusesBadOptionsAtParseTime) {
  const fs::path dir = fresh_process_temp_dir("auxft_serve_cli");
  const fs::path model = write_tiny_detector(dir);
  const std::vector<std::pair<std::vector<std::string>, std::string>> cases = {
      {{"--port", "70000"}, "65535"},
      {{"--port", "-1"}, "65535"},
      {{"--max-upload-mb", "0"}, "1024"},
      {{"--max-upload-mb", "100000"}, "1024"},
      {{"--max-pixels", "0"}, "--max-pixels"},
      {{"--conf", "2"}, "--conf"},
      {{"--timeout", "0"}, "--timeout"},
      {{"--features", "oracle-multi"}, "--features"},
      {{"--imgsz", "5000"}, "4096"},
  };
  for (const auto& [args, want] : cases) {
    std::vector<std::string> a = {"serve", "--model", model.string(), "--store", (dir / "s.json").string()};
    a.insert(a.end(), args.begin(), args.end());
    const CliRun r = run_cli(a, dir);
    EXPECT_NE(r.code, 0) << args[0] << " " << args[1];
    EXPECT_FALSE(r.signalled);
    EXPECT_NE(r.output.find(want), std::string::npos) << args[0] << " " << args[1] << ": " << r.output;
  }
  const CliRun help = run_cli({"serve", "--help"}, dir);
  for (const char* opt : {"--model", "--store", "--host", "--port", "--token", "--imgsz", "--conf", "--iou",
                          "--max-upload-mb", "--max-pixels", "--threads", "--timeout", "--features"})
    EXPECT_NE(help.output.find(opt), std::string::npos) << opt;
}

}  // namespace
