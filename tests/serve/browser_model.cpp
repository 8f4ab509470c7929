// serve_browser_model OUT.safetensors: writes the small detector the browser
// test (tests/serve/browser_test.py) serves. YOLOv8n with classes "mug",
// "bottle", "book" at its seeded random init, except the head biases. A random
// head scores every anchor of a level nearly alike, so the detections are a
// grid, not objects: only the stride-32 level may say "mug" (about 0.95), the
// other classes and levels never score, and each box side sits 2 strides from
// its anchor (boxes 4 strides wide); NMS at --iou 0.1 thins the grid to ten
// boxes. What the test checks is the page and the names, not the detector.
#include <cstdio>
#include <exception>
#include <string>

#include "nn/safetensors.h"
#include "nn/yolo/yolov8.h"
#include "nn/yolo/yolov8_io.h"

namespace {

constexpr float mug_logit = 3.0f;
constexpr char stride32_cls_bias[] = "model.22.cv3.2.2.bias";
constexpr int dfl_bins = 16;
constexpr int side_distance_bin = 2;  // each box side 2 strides from the anchor point

void write_model(const std::string& path) {
  auxft::nn::YoloV8 m({'n', 3, 0, true});
  auxft::nn::NamedTensors state = m.state_dict();
  for (auto& [key, t] : state) {
    if (key.find(".2.bias") == std::string::npos) continue;
    if (key.rfind("model.22.cv3.", 0) == 0) {
      float* b = t.data<float>();
      b[0] = key == stride32_cls_bias ? mug_logit : -30.0f;
      b[1] = b[2] = -30.0f;
    } else if (key.rfind("model.22.cv2.", 0) == 0) {
      t.fill_(0.0);
      for (int side = 0; side < 4; ++side) t.data<float>()[side * dfl_bins + side_distance_bin] = 12.0f;
    }
  }
  auxft::nn::write_safetensors(path, state, auxft::nn::yolov8_metadata(m, {"mug", "bottle", "book"}));
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s OUT.safetensors\n", argv[0]);
    return 2;
  }
  try {
    write_model(argv[1]);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "serve_browser_model: %s: %s\n", argv[1], e.what());
    return 1;
  }
  return 0;
}
