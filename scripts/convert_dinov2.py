#!/usr/bin/env python3
"""Convert a DINOv2 ViT-S/14 PyTorch checkpoint to safetensors for auxft.

For users with PyTorch; auxft itself never runs Python. Typical use, with the
official torch-hub checkpoint (see docs/oracle.md):

    wget https://dl.fbaipublicfiles.com/dinov2/dinov2_vits14/dinov2_vits14_pretrain.pth
    python3 scripts/convert_dinov2.py dinov2_vits14_pretrain.pth dinov2_vits14.safetensors
    auxft cache-oracle --data data.yaml --oracle dinov2-vits14 \
        --weights dinov2_vits14.safetensors --out CACHE

The input may be the torch-hub state dict (`cls_token`, `blocks.0.attn.qkv.weight`,
...) or a Hugging Face `Dinov2Model` pytorch_model.bin (`embeddings.*`,
`encoder.layer.0.attention.attention.query.weight`, ...); auxft reads both
namings, so the names are kept as they are. The script checks that the
tensors are exactly those of ViT-S/14 (175 hub tensors, 22,056,576
parameters, shapes of shared/spec/dinov2.md §5) before writing, and writes
float32 with a hand-written safetensors writer (no `safetensors` package
needed): u64 little-endian header length, JSON header, raw data.
"""
import argparse
import os
import sys

import torch
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from safetensors_io import save_safetensors  # noqa: E402

D, DEPTH, HIDDEN, PATCH, NPOS = 384, 12, 1536, 14, 1370


def hub_shapes():
    s = {
        "cls_token": (1, 1, D),
        "pos_embed": (1, NPOS, D),
        "mask_token": (1, D),
        "patch_embed.proj.weight": (D, 3, PATCH, PATCH),
        "patch_embed.proj.bias": (D,),
        "norm.weight": (D,),
        "norm.bias": (D,),
    }
    for i in range(DEPTH):
        p = f"blocks.{i}."
        s.update({
            p + "norm1.weight": (D,), p + "norm1.bias": (D,),
            p + "attn.qkv.weight": (3 * D, D), p + "attn.qkv.bias": (3 * D,),
            p + "attn.proj.weight": (D, D), p + "attn.proj.bias": (D,),
            p + "ls1.gamma": (D,),
            p + "norm2.weight": (D,), p + "norm2.bias": (D,),
            p + "mlp.fc1.weight": (HIDDEN, D), p + "mlp.fc1.bias": (HIDDEN,),
            p + "mlp.fc2.weight": (D, HIDDEN), p + "mlp.fc2.bias": (D,),
            p + "ls2.gamma": (D,),
        })
    return s


def hf_shapes():
    s = {
        "embeddings.cls_token": (1, 1, D),
        "embeddings.mask_token": (1, D),
        "embeddings.position_embeddings": (1, NPOS, D),
        "embeddings.patch_embeddings.projection.weight": (D, 3, PATCH, PATCH),
        "embeddings.patch_embeddings.projection.bias": (D,),
        "layernorm.weight": (D,),
        "layernorm.bias": (D,),
    }
    for i in range(DEPTH):
        p = f"encoder.layer.{i}."
        for n in ("norm1", "norm2"):
            s[p + n + ".weight"] = (D,)
            s[p + n + ".bias"] = (D,)
        for n in ("query", "key", "value"):
            s[p + f"attention.attention.{n}.weight"] = (D, D)
            s[p + f"attention.attention.{n}.bias"] = (D,)
        s[p + "attention.output.dense.weight"] = (D, D)
        s[p + "attention.output.dense.bias"] = (D,)
        s[p + "layer_scale1.lambda1"] = (D,)
        s[p + "layer_scale2.lambda1"] = (D,)
        s[p + "mlp.fc1.weight"] = (HIDDEN, D)
        s[p + "mlp.fc1.bias"] = (HIDDEN,)
        s[p + "mlp.fc2.weight"] = (D, HIDDEN)
        s[p + "mlp.fc2.bias"] = (D,)
    return s


def load_state_dict(path):
    try:
        obj = torch.load(path, map_location="cpu")
    except Exception as e:  # not a torch pickle / zip
        sys.exit(f"{path}: cannot read as a PyTorch checkpoint: {e}")
    for key in ("model", "state_dict", "teacher"):  # common wrappers of training checkpoints
        if isinstance(obj, dict) and key in obj and isinstance(obj[key], dict):
            obj = obj[key]
    if not isinstance(obj, dict):
        sys.exit(f"{path}: expected a state dict, got {type(obj).__name__}")
    sd = {k: v for k, v in obj.items() if torch.is_tensor(v)}
    # Hugging Face exports of Dinov2ForImageClassification prefix the backbone.
    if any(k.startswith("dinov2.") for k in sd):
        sd = {k[len("dinov2."):]: v for k, v in sd.items() if k.startswith("dinov2.")}
    # A "backbone." or "module." prefix (DDP, some training repos).
    for prefix in ("module.", "backbone."):
        if sd and all(k.startswith(prefix) for k in sd):
            sd = {k[len(prefix):]: v for k, v in sd.items()}
    return sd


def check(sd):
    """Returns the naming ('torch-hub' or 'hugging-face'), or exits listing every problem."""
    naming, want = ("hugging-face", hf_shapes()) if any(k.startswith("embeddings.") for k in sd) else \
        ("torch-hub", hub_shapes())
    problems = []
    for k, shape in want.items():
        if k not in sd:
            problems.append(f"missing {k} {shape}")
        elif tuple(sd[k].shape) != shape:
            problems.append(f"{k}: shape {tuple(sd[k].shape)}, expected {shape}")
    extra = sorted(set(sd) - set(want))
    problems += [f"unexpected {k} {tuple(sd[k].shape)}" for k in extra]
    if problems:
        sys.exit(f"not a DINOv2 ViT-S/14 state dict ({naming} names):\n  " + "\n  ".join(problems))
    return naming




def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("src", help="dinov2_vits14_pretrain.pth (torch-hub) or a Hugging Face pytorch_model.bin")
    ap.add_argument("dst", help="output .safetensors")
    args = ap.parse_args()
    sd = load_state_dict(args.src)
    naming = check(sd)
    n = sum(v.numel() for v in sd.values())
    if n != 22056576:
        sys.exit(f"{args.src}: {n} parameters, expected 22,056,576")
    save_safetensors(args.dst, sd, {"format": "pt", "names": naming, "source": os.path.basename(args.src),
                                     "model": "dinov2_vits14"}, cast_float32=True)
    print(f"wrote {args.dst}: {len(sd)} tensors, {n:,} parameters, {naming} names")


if __name__ == "__main__":
    main()
