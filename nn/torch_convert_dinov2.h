// The DINOv2 half of nn/torch_convert.h: scripts/convert_dinov2.py's
// load_state_dict and check, on a TorchCheckpoint.
#pragma once

#include "nn/torch_checkpoint.h"
#include "nn/torch_convert.h"

namespace auxft::nn {

bool looks_like_dinov2(const TorchCheckpoint& ck);
ConvertedCheckpoint convert_dinov2(const TorchCheckpoint& ck);

}  // namespace auxft::nn
