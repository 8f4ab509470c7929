// The frozen graph of a YOLOv8 (and its Translator) from the modules
// themselves: each module emits its nodes beside its forward (nn/frozen/
// builder.h), so topology, repeats and widths are the modules', written once.
#pragma once

#include <cstdint>

#include "nn/frozen/graph.h"
#include "nn/module.h"
#include "nn/translator.h"
#include "nn/yolo/yolov8.h"

namespace auxft::nn::frozen {

// folded: the modules' state dict with every Conv block's BatchNorm folded
// (export/fold_bn.h): the weights come from it, checked against the
// modules' shapes; the modules' own tensors are not read (a shape-only
// model, YoloV8Options::init = false, will do). translator may be null.
// Sets the outputs (feats, maps, r1), the decode constants, the channel
// widths and the liveness. Throws std::runtime_error naming a missing or
// wrong-shaped tensor.
Graph freeze(const YoloV8& yolo, const Translator* translator, const NamedTensors& folded, int64_t oracle_patch = 14);

}  // namespace auxft::nn::frozen
