// bench_serve: latency of `auxft serve`'s detect and enroll per image, as a
// client sees it (loopback HTTP, the request sent whole, the answer read whole)
// and as the server reports it (timing_ms.total).
//
// Writes a YOLOv8n (80 classes, seeded random init: the cost of a real n
// model; random weights find few boxes, which NMS and personalize then skip),
// N synthetic 640x480 JPEGs, starts `auxft serve --port 0` on them, posts each
// image to /api/detect, then enrols a box of it under one of 5 names
// (/api/enroll with the image_id, so 1-5+ support photos per name) and, after
// the enrolments, detects again with the instances in the store. Prints
// median / p90 / max ms of each step.
//
// Usage: bench_serve [--auxft build/apps/auxft] [--images 20] [--imgsz 640] [--threads 2]
#include <arpa/inet.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "nn/safetensors.h"
#include "nn/yolo/yolov8.h"
#include "nn/yolo/yolov8_io.h"

namespace {
namespace fs = std::filesystem;
using nlohmann::json;

double now_ms() {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

// ---- the server as a child process ----
struct ServerProcess {
  pid_t pid = -1;
  int port = 0;
  std::thread drain;  // reads the rest of the child's stdout, so it never meets a closed pipe

  ServerProcess(const std::string& exe, const std::vector<std::string>& args) {
    int out[2];
    if (pipe(out) != 0) throw std::runtime_error("pipe failed");
    pid = fork();
    if (pid == 0) {
      dup2(out[1], STDOUT_FILENO);
      close(out[0]);
      std::vector<char*> argv{const_cast<char*>(exe.c_str()), const_cast<char*>("serve")};
      for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
      argv.push_back(nullptr);
      execv(exe.c_str(), argv.data());
      std::perror(exe.c_str());
      _exit(127);
    }
    close(out[1]);
    const std::string line = read_line(out[0]);  // "auxft serve: listening on http://127.0.0.1:PORT (...)"
    drain = std::thread([fd = out[0]] {
      char buf[4096];
      while (read(fd, buf, sizeof buf) > 0) {
      }
      close(fd);
    });
    const size_t colon = line.rfind(':', line.find(" (") == std::string::npos ? std::string::npos : line.find(" ("));
    if (line.find("listening on http://") == std::string::npos || colon == std::string::npos)
      throw std::runtime_error("auxft serve did not start: \"" + line + "\"");
    port = std::atoi(line.c_str() + colon + 1);
  }
  ~ServerProcess() {
    if (pid > 0) {
      kill(pid, SIGTERM);
      waitpid(pid, nullptr, 0);
    }
    if (drain.joinable()) drain.join();
  }
  static std::string read_line(int fd) {
    std::string line;
    char c;
    while (read(fd, &c, 1) == 1 && c != '\n') line += c;
    return line;
  }
};

// ---- one HTTP/1.1 request over a fresh loopback connection ----
struct Reply {
  int status = 0;
  json body;
};

Reply http_post(int port, const std::string& path, const std::string& type, const std::string& body) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(port));
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (fd < 0 || connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
    if (fd >= 0) close(fd);
    throw std::runtime_error("cannot connect to 127.0.0.1:" + std::to_string(port));
  }
  std::string req = "POST " + path + " HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\nContent-Type: " + type +
                    "\r\nContent-Length: " + std::to_string(body.size()) + "\r\n\r\n" + body;
  for (size_t sent = 0; sent < req.size();) {
    const ssize_t n = send(fd, req.data() + sent, req.size() - sent, MSG_NOSIGNAL);
    if (n <= 0) break;
    sent += static_cast<size_t>(n);
  }
  std::string raw;
  char buf[65536];
  for (ssize_t n; (n = recv(fd, buf, sizeof buf, 0)) > 0;) raw.append(buf, static_cast<size_t>(n));
  close(fd);
  Reply r;
  if (raw.rfind("HTTP/1.1 ", 0) == 0) r.status = std::atoi(raw.c_str() + 9);
  const size_t head_end = raw.find("\r\n\r\n");
  if (head_end != std::string::npos) r.body = json::parse(raw.substr(head_end + 4), nullptr, false);
  if (r.status != 200) throw std::runtime_error(path + ": HTTP " + std::to_string(r.status) + " " + r.body.dump());
  return r;
}

// ---- inputs ----
fs::path write_model(const fs::path& dir) {
  auxft::nn::YoloV8 m({'n', 80, 0, true});
  const fs::path p = dir / "yolov8n_random.safetensors";
  auxft::nn::write_safetensors(p.string(), m.state_dict(), auxft::nn::yolov8_metadata(m));
  return p;
}

// Image i: a shaded background with two coloured rectangles that move with i.
std::string jpeg_image(int i) {
  cv::Mat img(480, 640, CV_8UC3);
  for (int y = 0; y < img.rows; ++y) img.row(y).setTo(cv::Scalar(180 - y / 4, 170, 150 + (i * 7) % 60));
  cv::rectangle(img, cv::Rect(60 + 13 * i % 200, 80, 160, 200), cv::Scalar(40, 40, 200), cv::FILLED);
  cv::rectangle(img, cv::Rect(380, 120 + 11 * i % 150, 140, 180), cv::Scalar(200, 90, 30), cv::FILLED);
  std::vector<uchar> bytes;
  cv::imencode(".jpg", img, bytes, {cv::IMWRITE_JPEG_QUALITY, 90});
  return std::string(bytes.begin(), bytes.end());
}

// ---- statistics ----
struct Series {
  explicit Series(std::string n) : name(std::move(n)) {}
  std::string name;
  std::vector<double> ms;
  void print() const {
    std::vector<double> s = ms;
    std::sort(s.begin(), s.end());
    const auto at = [&](double q) { return s[std::min(s.size() - 1, static_cast<size_t>(q * (s.size() - 1) + 0.5))]; };
    std::printf("%-34s n=%-3zu median %7.1f ms   p90 %7.1f ms   max %7.1f ms\n", name.c_str(), s.size(), at(0.5),
                at(0.9), s.back());
  }
};

struct Options {
  std::string auxft = "build/apps/auxft";
  int images = 20, imgsz = 640, threads = 2;
};

Options parse(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (i + 1 >= argc) throw std::runtime_error(a + ": needs a value (usage: see the header of bench/bench_serve.cpp)");
    const std::string v = argv[++i];
    if (a == "--auxft") o.auxft = v;
    else if (a == "--images") o.images = std::max(1, std::atoi(v.c_str()));
    else if (a == "--imgsz") o.imgsz = std::atoi(v.c_str());
    else if (a == "--threads") o.threads = std::max(1, std::atoi(v.c_str()));
    else throw std::runtime_error("unknown option " + a);
  }
  return o;
}

void measure(const Options& o, const fs::path& model, const fs::path& dir);

void run(const Options& o) {
  const fs::path dir = fs::temp_directory_path() / ("auxft_bench_serve_" + std::to_string(getpid()));
  fs::create_directories(dir);
  measure(o, write_model(dir), dir);
  fs::remove_all(dir);
}

void measure(const Options& o, const fs::path& model, const fs::path& dir) {
  ServerProcess server(o.auxft, {"--model", model.string(), "--store", (dir / "store.json").string(), "--port", "0",
                                 "--imgsz", std::to_string(o.imgsz), "--threads", std::to_string(o.threads)});
  std::printf("bench_serve: %d images 640x480 JPEG, yolov8n (80 classes) at imgsz %d, %d threads, port %d\n",
              o.images, o.imgsz, o.threads, server.port);
  std::vector<std::string> images;
  for (int i = 0; i < o.images; ++i) images.push_back(jpeg_image(i));
  http_post(server.port, "/api/detect", "image/jpeg", images[0]);  // warm-up: allocator caches, anchors

  Series detect{"detect (client, empty store)"}, detect_server{"detect (server timing_ms.total)"};
  Series enroll{"enroll (client)"}, enroll_server{"enroll (server timing_ms.total)"};
  Series detect_named{"detect (client, 5 instances)"};
  for (const std::string& img : images) {
    const double t0 = now_ms();
    const Reply r = http_post(server.port, "/api/detect", "image/jpeg", img);
    detect.ms.push_back(now_ms() - t0);
    detect_server.ms.push_back(r.body["timing_ms"]["total"].get<double>());
  }
  for (size_t i = 0; i < images.size(); ++i) {
    // A fresh (untimed) detect first: the server keeps only the last 16 images by image_id.
    const std::string id = http_post(server.port, "/api/detect", "image/jpeg", images[i]).body["image_id"];
    const json req = {{"image_id", id}, {"box", {60 + 13 * i % 200, 80, 220 + 13 * i % 200, 280}},
                      {"name", "object " + std::to_string(i % 5)}, {"coarse", 0}};
    const double t0 = now_ms();
    const Reply r = http_post(server.port, "/api/enroll", "application/json", req.dump());
    enroll.ms.push_back(now_ms() - t0);
    enroll_server.ms.push_back(r.body["timing_ms"]["total"].get<double>());
  }
  for (const std::string& img : images) {
    const double t0 = now_ms();
    http_post(server.port, "/api/detect", "image/jpeg", img);
    detect_named.ms.push_back(now_ms() - t0);
  }
  for (const Series* s : {&detect, &detect_server, &detect_named, &enroll, &enroll_server}) s->print();
}

}  // namespace

int main(int argc, char** argv) {
  try {
    run(parse(argc, argv));
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_serve: %s\n", e.what());
    return 1;
  }
  return 0;
}
