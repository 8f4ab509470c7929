#!/usr/bin/env python3
"""Convert an ultralytics YOLOv8 detection checkpoint (.pt) to safetensors for auxft.

    python3 scripts/convert_ultralytics.py yolov8n.pt                 # -> yolov8n.safetensors
    python3 scripts/convert_ultralytics.py runs/detect/train/weights/best.pt -o best.safetensors

Needs PyTorch and the `ultralytics` package (the .pt pickles a whole
DetectionModel, which only unpickles with ultralytics' classes installed). It
runs outside the C++ build; no test needs it.

What it writes:
  - every state-dict entry under its ultralytics name (model.0.conv.weight,
    model.0.bn.running_var, ..., model.22.dfl.conv.weight), as float32
    (num_batches_tracked as int64): the EMA weights when the checkpoint has
    them (what ultralytics itself loads), cast from FP16;
  - __metadata__: auxft.model (yolov8n ... yolov8x), auxft.nc, auxft.names
    (JSON list) and auxft.source.
A plain state dict saved with torch.save(model.state_dict()) is accepted too
(then pass --scale when the file name does not contain it).

Load it with `auxft detect --weights yolov8n.safetensors --source img.jpg`.
"""
import argparse
import json
import os
import re
import sys
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from safetensors_io import save_safetensors  # noqa: E402




def scale_of(model, path, override):
    if override:
        return override
    yaml = getattr(model, "yaml", None) or {}
    if isinstance(yaml, dict):
        if yaml.get("scale") in tuple("nsmlx"):
            return yaml["scale"]
        m = re.search(r"yolov8([nsmlx])", str(yaml.get("yaml_file", "")))
        if m:
            return m.group(1)
    m = re.search(r"yolov8([nsmlx])", os.path.basename(path))
    if m:
        return m.group(1)
    raise SystemExit("cannot tell the model scale: pass --scale n|s|m|l|x")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("pt", help="ultralytics checkpoint (.pt) or a torch.save'd state dict")
    ap.add_argument("-o", "--output", help="output .safetensors (default: next to the input)")
    ap.add_argument("--scale", choices=list("nsmlx"), help="model scale when it cannot be read from the file")
    a = ap.parse_args()
    import torch

    try:
        ckpt = torch.load(a.pt, map_location="cpu", weights_only=False)
    except TypeError:  # torch < 1.13 has no weights_only
        ckpt = torch.load(a.pt, map_location="cpu")
    except ModuleNotFoundError as e:
        raise SystemExit(f"{a.pt}: unpickling needs the ultralytics package ({e}); pip install ultralytics")

    model, names = None, None
    if isinstance(ckpt, dict) and all(torch.is_tensor(v) for v in ckpt.values()):
        sd = ckpt
    else:
        model = ckpt
        if isinstance(ckpt, dict):  # prefer the EMA weights, as ultralytics' loader does
            model = ckpt.get("ema") if ckpt.get("ema") is not None else ckpt.get("model")
        if model is None:
            raise SystemExit(f"{a.pt}: no 'ema' or 'model' entry")
        model = model.float()
        sd = model.state_dict()
        names = getattr(model, "names", None)
    if "model.0.conv.weight" not in sd or "model.22.dfl.conv.weight" not in sd:
        raise SystemExit(f"{a.pt}: not a YOLOv8 detection state dict (no model.0.conv.weight / model.22.dfl)")
    if any(k.startswith("model.22.cv4") or k.startswith("model.22.proto") for k in sd):
        raise SystemExit(f"{a.pt}: a segmentation/pose head; only detection models are supported")
    nc = int(sd["model.22.cv3.0.2.bias"].shape[0])
    scale = scale_of(model, a.pt, a.scale)
    if isinstance(names, dict):
        names = [names[i] for i in sorted(names)]
    meta = {"auxft.model": f"yolov8{scale}", "auxft.nc": str(nc), "format": "pt"}
    if names:
        meta["auxft.names"] = json.dumps(list(names))
    version = ckpt.get("version", "") if isinstance(ckpt, dict) else ""
    meta["auxft.source"] = f"ultralytics {version} {os.path.basename(a.pt)}".replace("  ", " ")
    out = a.output or os.path.splitext(a.pt)[0] + ".safetensors"
    save_safetensors(out, sd, meta, cast_float32=True)
    print(f"{a.pt} -> {out}: yolov8{scale}, nc={nc}, {len(sd)} tensors, "
          f"{sum(v.numel() for k, v in sd.items() if 'num_batches' not in k and 'running' not in k):,} parameters")
    return 0


if __name__ == "__main__":
    sys.exit(main())
