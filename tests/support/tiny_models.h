// Tiny model files for tests that run the CLI on a real checkpoint.
#pragma once

#include <filesystem>
#include <string>

#include "nn/safetensors.h"
#include "nn/yolo/yolov8.h"
#include "nn/yolo/yolov8_io.h"

namespace auxft::testing {

// <dir>/<file_name>: yolov8n with classes "cat" (scores near 0.5
// everywhere) and "dog" (never scores), boxes about 2 strides wide: many cat
// detections at conf 0.25. No Translator (features last / concat only).
inline std::filesystem::path write_tiny_detector(const std::filesystem::path& dir,
                                                 const std::string& file_name = "model.safetensors") {
  const std::filesystem::path p = dir / file_name;
  nn::YoloV8 m({'n', 2, 4, true});
  nn::NamedTensors state = m.state_dict();
  for (auto& [k, t] : state)
    if (k.rfind("model.22.cv3.", 0) == 0 && k.find(".2.bias") != std::string::npos) {
      t.fill_(0.0);
      t.data<float>()[1] = -30.0f;
    } else if (k.rfind("model.22.cv2.", 0) == 0 && k.find(".2.bias") != std::string::npos) {
      t.fill_(0.0);
      for (int side = 0; side < 4; ++side) t.data<float>()[side * 16 + 1] = 10.0f;
    }
  nn::write_safetensors(p.string(), state, nn::yolov8_metadata(m, {"cat", "dog"}));
  return p;
}

}  // namespace auxft::testing
