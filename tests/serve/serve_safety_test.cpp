// issue 16 item 3: bad requests against the running `auxft serve` leave it up
// and the store intact: the token, an oversized body, non-image bytes, image
// headers claiming huge sizes, bad JSON, hostile names, parallel enrolls and
// a slow client.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>

#include <gtest/gtest.h>

#include <chrono>
#include <set>
#include <thread>

#include "personalize/store.h"
#include "tests/serve/serve_test_util.h"

namespace {

using namespace auxft::testing;
namespace pz = auxft::personalize;
using Clock = std::chrono::steady_clock;

void expect_alive(const ServeFixture& f) {
  const auto h = f.client().Get("/api/health");
  ASSERT_TRUE(h) << "the server stopped answering";
  EXPECT_EQ(h->status, 200);
}

// Status and the one-line {"error"} message of an answer.
void expect_error(const httplib::Result& r, int status, const std::string& part, const std::string& what) {
  ASSERT_TRUE(r) << what << ": no answer";
  EXPECT_EQ(r->status, status) << what << ": " << r->body;
  const json j = body_json(r);
  ASSERT_TRUE(j.is_object() && j.contains("error")) << what << ": " << r->body;
  const std::string msg = j["error"].get<std::string>();
  EXPECT_NE(msg.find(part), std::string::npos) << what << ": " << msg;
  EXPECT_EQ(msg.find('\n'), std::string::npos) << what << ": " << msg;
}

uint32_t crc32(const std::string& s) {
  uint32_t c = 0xFFFFFFFFu;
  for (unsigned char b : s) {
    c ^= b;
    for (int k = 0; k < 8; ++k) c = (c >> 1) ^ (0xEDB88320u & (0u - (c & 1u)));
  }
  return ~c;
}

std::string be32(uint32_t v) {
  return {static_cast<char>(v >> 24), static_cast<char>(v >> 16), static_cast<char>(v >> 8), static_cast<char>(v)};
}

// A well-formed PNG start: signature, an IHDR with these dimensions and a correct CRC, an empty IDAT, IEND.
std::string png_claiming(uint32_t w, uint32_t h) {
  auto chunk = [](const std::string& type, const std::string& data) {
    return be32(static_cast<uint32_t>(data.size())) + type + data + be32(crc32(type + data));
  };
  const std::string ihdr = be32(w) + be32(h) + std::string("\x08\x02\x00\x00\x00", 5);
  return std::string("\x89PNG\r\n\x1a\n", 8) + chunk("IHDR", ihdr) + chunk("IDAT", "") + chunk("IEND", "");
}

// A JPEG start whose SOF0 frame header claims w x h.
std::string jpeg_claiming(uint16_t w, uint16_t h) {
  std::string s("\xFF\xD8\xFF\xE0\x00\x10JFIF\x00\x01\x01\x00\x00\x01\x00\x01\x00\x00", 20);
  s += std::string("\xFF\xC0\x00\x11\x08", 5);
  s += {static_cast<char>(h >> 8), static_cast<char>(h), static_cast<char>(w >> 8), static_cast<char>(w)};
  s += std::string("\x03\x01\x22\x00\x02\x11\x01\x03\x11\x01\xFF\xD9", 12);
  return s;
}

TEST(ServeSafety, TokenGuardsEveryChangeButNotReads) {
  ServeFixture f("token", {"--token", "s3cret"});
  EXPECT_EQ(body_json(f.client().Get("/api/model"))["token_required"], true);
  const json d = body_json(f.detect(png_bytes(serve_picture())));  // reads need no token
  ASSERT_TRUE(d.contains("image_id")) << d;
  const json body = {{"image_id", d["image_id"]}, {"box", {30, 10, 58, 40}}, {"name", "mine"}, {"coarse", 0}};
  expect_error(f.enroll(body), 401, "X-Auxft-Token", "no token");
  expect_error(f.enroll(body, {{"X-Auxft-Token", "s3cre"}}), 401, "wrong token", "short token");
  expect_error(f.enroll(body, {{"X-Auxft-Token", "s3cret!"}}), 401, "wrong token", "long token");
  EXPECT_FALSE(fs::exists(f.store));
  ASSERT_EQ(f.enroll(body, {{"X-Auxft-Token", "s3cret"}})->status, 200);
  expect_error(f.client().Delete("/api/instances/mine"), 401, "X-Auxft-Token", "delete");
  expect_error(f.client().Post("/api/instances/mine/rename", R"({"to":"x"})", "application/json"), 401, "X-Auxft-Token",
               "rename");
  EXPECT_EQ(f.client().Get("/api/instances")->status, 200);
  EXPECT_EQ(f.client().Delete("/api/instances/mine", {{"X-Auxft-Token", "s3cret"}})->status, 200);
}

TEST(ServeSafety, OversizedBodyIs413AndTheServerGoesOn) {
  ServeFixture f("bigbody", {"--max-upload-mb", "1"});
  const std::string big((1 << 20) + 100, 'x');
  expect_error(f.detect(big), 413, "1 MiB", "raw body");
  expect_alive(f);
  httplib::MultipartFormDataItems form = {{"image", big, "big.png", "image/png"}};
  expect_error(f.client().Post("/api/detect", form), 413, "--max-upload-mb", "multipart");
  expect_alive(f);
  EXPECT_EQ(f.detect(png_bytes(serve_picture()))->status, 200);  // just under the limit still works
}

TEST(ServeSafety, NonImageBytesAre400) {
  ServeFixture f("notimage");
  const std::string png = png_bytes(serve_picture());
  expect_error(f.detect("hello, this is not an image"), 400, "not a PNG, JPEG", "text");
  expect_error(f.detect(""), 400, "empty", "empty body");
  expect_error(f.detect(png.substr(0, 20)), 400, "truncated PNG header", "cut header");
  expect_error(f.detect(png.substr(0, 60)), 400, "cannot decode", "truncated PNG");
  expect_error(f.detect(png_claiming(64, 48)), 400, "cannot decode", "header without pixels");
  expect_error(f.detect(png_claiming(0, 48)), 400, "0x48", "zero width");
  expect_error(f.client().Post("/api/detect", httplib::MultipartFormDataItems{{"file", png, "a.png", "image/png"}}), 400,
               "'image'", "multipart without image");
  expect_alive(f);
}

TEST(ServeSafety, HugeImageHeadersAreRefusedBeforeDecoding) {
  ServeFixture f("hugeimage");
  const auto t0 = Clock::now();
  expect_error(f.detect(png_claiming(100000, 100000)), 413, "100000x100000", "PNG 100000x100000");
  // Under OpenCV's own 2^30-pixel limit, over ours: the refusal is this server's.
  expect_error(f.detect(png_claiming(10000, 5000)), 413, "--max-pixels", "PNG 10000x5000");
  expect_error(f.detect(jpeg_claiming(65500, 65500)), 413, "65500x65500", "JPEG SOF0 65500x65500");
  EXPECT_LT(std::chrono::duration<double>(Clock::now() - t0).count(), 10.0);
  expect_alive(f);
  // Nothing near a decoded 100000x100000 image was ever allocated.
  std::ifstream status("/proc/" + std::to_string(f.server->pid()) + "/status");
  for (std::string line; std::getline(status, line);)
    if (line.rfind("VmHWM:", 0) == 0) {
      EXPECT_LT(std::stoll(line.substr(6)), 2'000'000) << line;  // kB
    }
}

TEST(ServeSafety, PixelLimitIsConfigurable) {
  ServeFixture f("pixels", {"--max-pixels", "3000"});
  expect_error(f.detect(png_bytes(serve_picture())), 413, "64x48 = 3072 pixels", "64x48 over 3000");
  const cv::Mat small(40, 50, CV_8UC3, cv::Scalar(1, 2, 3));
  EXPECT_EQ(f.detect(png_bytes(small))->status, 200);
}

TEST(ServeSafety, BadEnrollRequestsAre400) {
  ServeFixture f("badjson");
  const json d = body_json(f.detect(png_bytes(serve_picture())));
  const json id = d["image_id"];
  auto post = [&](const std::string& raw) { return f.client().Post("/api/enroll", raw, "application/json"); };
  expect_error(post("{not json"), 400, "JSON", "broken JSON");
  expect_error(post("[1, 2]"), 400, "JSON object", "array");
  expect_error(post(""), 400, "JSON", "empty");
  const json good = {{"image_id", id}, {"box", {30, 10, 58, 40}}, {"name", "ok"}, {"coarse", "cat"}};
  auto with = [&](const std::string& key, const json& v) {
    json b = good;
    if (v.is_null()) {
      b.erase(key);
    } else {
      b[key] = v;
    }
    return f.enroll(b);
  };
  expect_error(with("image_id", nullptr), 400, "image_id", "no image_id");
  expect_error(with("image_id", "0123456789abcdef"), 404, "image_id", "unknown image_id");
  expect_error(with("image_id", 5), 400, "image_id", "numeric image_id");
  expect_error(with("box", {1, 2, 3}), 400, "4 numbers", "3 numbers");
  expect_error(with("box", {"a", "b", "c", "d"}), 400, "non-number", "strings");
  expect_error(with("box", {0, 0, 1e300, 10}), 400, "[-1e6, 1e6]", "huge coordinate");
  expect_error(with("box", {40, 10, 30, 40}), 400, "empty", "x1 < x0");
  expect_error(with("box", {1000, 1000, 1010, 1010}), 400, "outside", "box outside the image");
  expect_error(with("box", "30,10,58,40"), 400, "box", "box as a string");
  expect_error(with("name", 7), 400, "name", "numeric name");
  expect_error(with("coarse", "horse"), 400, "coarse", "unknown class name");
  expect_error(with("coarse", 7), 400, "coarse", "class id out of range");
  expect_error(with("coarse", -1), 400, "coarse", "negative class id");
  expect_error(with("coarse", json::array()), 400, "coarse", "coarse array");
  httplib::MultipartFormDataItems form = {{"image", png_bytes(serve_picture()), "a.png", "image/png"},
                                          {"box", "1,2,3", "", ""}, {"name", "x", "", ""}};
  expect_error(f.client().Post("/api/enroll", form), 400, "box", "multipart box of 3");
  EXPECT_FALSE(fs::exists(f.store));  // nothing was enrolled
  expect_alive(f);
}

TEST(ServeSafety, HostileNamesAre400AndNeverTouchTheStore) {
  ServeFixture f("names");
  const json d = body_json(f.detect(png_bytes(serve_picture())));
  const std::vector<std::pair<std::string, std::string>> names = {
      {"../x", "'/'"}, {"a\nb", "control"}, {std::string(300, 'n'), "at most 64 bytes"}, {"", "empty"},
      {" lead", "space"}, {"trail ", "space"}, {"a\\b", "'/'"}, {std::string("nul\0x", 5), "control"}};
  for (const auto& [name, rule] : names)
    expect_error(f.enroll({{"image_id", d["image_id"]}, {"box", {30, 10, 58, 40}}, {"name", name}, {"coarse", 0}}), 400,
                 rule, "name '" + name + "'");
  // Bytes that are not UTF-8 cannot be a JSON string; a multipart form carries them as they are.
  for (const std::string name : {"bad\xff", "\xc0\xaf"}) {
    httplib::MultipartFormDataItems form = {{"image", png_bytes(serve_picture()), "a.png", "image/png"},
                                            {"box", "30,10,58,40", "", ""}, {"name", name, "", ""}, {"coarse", "0", "", ""}};
    expect_error(f.client().Post("/api/enroll", form), 400, "UTF-8", "multipart name");
  }
  EXPECT_FALSE(fs::exists(f.store));
  // A name of 64 bytes of UTF-8 (32 two-byte letters) is fine.
  std::string umlauts;
  for (int i = 0; i < 32; ++i) umlauts += "\xc3\xa4";
  const auto ok = f.enroll({{"image_id", d["image_id"]}, {"box", {30, 10, 58, 40}}, {"name", umlauts}, {"coarse", 0}});
  ASSERT_EQ(ok->status, 200) << ok->body;
  expect_error(f.client().Post("/api/instances/x/rename", json({{"to", "../../etc"}}).dump(), "application/json"), 400,
               "'/'", "rename to a path");
  const pz::PrototypeStore s = pz::PrototypeStore::load(f.store.string());
  ASSERT_EQ(s.instances.size(), 1u);
  EXPECT_EQ(s.instances[0].name, umlauts);
}

TEST(ServeSafety, ParallelEnrollsAllLandInTheStore) {
  ServeFixture f("parallel");
  const json d = body_json(f.detect(png_bytes(serve_picture())));
  std::vector<int> status(8, 0);
  std::vector<std::thread> threads;
  for (int i = 0; i < 8; ++i)
    threads.emplace_back([&, i] {
      const auto r = f.enroll({{"image_id", d["image_id"]}, {"box", {30.0 - i, 10, 58, 40}}, {"name", "inst " + std::to_string(i)},
                               {"coarse", "cat"}});
      status[static_cast<size_t>(i)] = r ? r->status : -1;
    });
  for (auto& t : threads) t.join();
  for (int i = 0; i < 8; ++i) EXPECT_EQ(status[static_cast<size_t>(i)], 200) << i;
  const pz::PrototypeStore s = pz::PrototypeStore::load(f.store.string());
  ASSERT_EQ(s.instances.size(), 8u);
  std::set<int> fines;
  std::set<std::string> got;
  for (const auto& inst : s.instances) fines.insert(inst.fine), got.insert(inst.name);
  EXPECT_EQ(fines.size(), 8u);
  EXPECT_EQ(got.size(), 8u);
  EXPECT_EQ(body_json(f.client().Get("/api/instances"))["instances"].size(), 8u);
}

TEST(ServeSafety, SlowClientTimesOutAndDoesNotBlockOthers) {
  ServeFixture f("slow", {"--timeout", "1"});
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  ASSERT_GE(fd, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(f.server->port()));
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ASSERT_EQ(::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr), 0);
  const std::string half = "POST /api/detect HTTP/1.1\r\nHost: x\r\nContent-Length: 1000\r\n\r\nabc";
  ASSERT_EQ(::send(fd, half.data(), half.size(), 0), static_cast<ssize_t>(half.size()));
  const auto t0 = Clock::now();
  expect_alive(f);  // served while the slow request hangs
  EXPECT_LT(std::chrono::duration<double>(Clock::now() - t0).count(), 0.9);
  // The server gives up on the slow one after its read timeout (1 s): the socket answers or closes.
  pollfd p{fd, POLLIN, 0};
  const int ready = ::poll(&p, 1, 6000);
  const double waited = std::chrono::duration<double>(Clock::now() - t0).count();
  EXPECT_EQ(ready, 1) << "the server still holds the slow connection after 6 s";
  EXPECT_GT(waited, 0.5);
  ::close(fd);
  expect_alive(f);
}

}  // namespace
