#!/usr/bin/env python3
"""Reference values for tests/nn/dinov2_parity_test.cpp.

An independent PyTorch ViT-S/14 written from shared/spec/dinov2.md (not the
dinov2 package): seeded random weights, written as safetensors with the
torch-hub names and again with the Hugging Face names (the format written by
hand: u64 LE header length, JSON header, raw little-endian data), and the
model's outputs as .npy. At 224 the forward runs in float64 on the float32
weights, so the C++ result is compared with (nearly) exact values; at 672 it
runs in float32 (time).

Usage: dinov2_ref.py OUT_DIR
"""
import math
import os
import sys

import numpy as np
import torch
import torch.nn.functional as F
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "..", "scripts"))
from safetensors_io import save_safetensors  # noqa: E402

D, DEPTH, HEADS, HIDDEN, PATCH, M = 384, 12, 6, 1536, 14, 37
EPS = 1e-6
MEAN = (0.485, 0.456, 0.406)
STD = (0.229, 0.224, 0.225)


def make_weights(seed):
    """The 175 hub tensors, float32, scaled so that attention is far from uniform."""
    g = torch.Generator().manual_seed(seed)

    def n(*shape, s=1.0):
        return torch.randn(*shape, generator=g, dtype=torch.float32) * s

    def u(*shape, lo, hi):
        return torch.rand(*shape, generator=g, dtype=torch.float32) * (hi - lo) + lo

    w = {}
    w["cls_token"] = n(1, 1, D, s=0.5)
    w["pos_embed"] = n(1, 1 + M * M, D, s=0.5)
    w["mask_token"] = n(1, D, s=0.1)
    w["patch_embed.proj.weight"] = n(D, 3, PATCH, PATCH, s=2.0 / math.sqrt(3 * PATCH * PATCH))
    w["patch_embed.proj.bias"] = n(D, s=0.1)
    for i in range(DEPTH):
        p = f"blocks.{i}."
        w[p + "norm1.weight"] = 1.0 + n(D, s=0.1)
        w[p + "norm1.bias"] = n(D, s=0.1)
        w[p + "attn.qkv.weight"] = n(3 * D, D, s=1.5 / math.sqrt(D))
        w[p + "attn.qkv.bias"] = n(3 * D, s=0.1)
        w[p + "attn.proj.weight"] = n(D, D, s=1.0 / math.sqrt(D))
        w[p + "attn.proj.bias"] = n(D, s=0.1)
        w[p + "ls1.gamma"] = u(D, lo=0.1, hi=1.0)
        w[p + "norm2.weight"] = 1.0 + n(D, s=0.1)
        w[p + "norm2.bias"] = n(D, s=0.1)
        w[p + "mlp.fc1.weight"] = n(HIDDEN, D, s=1.0 / math.sqrt(D))
        w[p + "mlp.fc1.bias"] = n(HIDDEN, s=0.1)
        w[p + "mlp.fc2.weight"] = n(D, HIDDEN, s=1.0 / math.sqrt(HIDDEN))
        w[p + "mlp.fc2.bias"] = n(D, s=0.1)
        w[p + "ls2.gamma"] = u(D, lo=0.1, hi=1.0)
    w["norm.weight"] = 1.0 + n(D, s=0.1)
    w["norm.bias"] = n(D, s=0.1)
    return w


def to_hf(w):
    """The Hugging Face Dinov2Model names (inverse of the hub -> HF conversion)."""
    hf = {
        "embeddings.cls_token": w["cls_token"],
        "embeddings.mask_token": w["mask_token"],
        "embeddings.position_embeddings": w["pos_embed"],
        "embeddings.patch_embeddings.projection.weight": w["patch_embed.proj.weight"],
        "embeddings.patch_embeddings.projection.bias": w["patch_embed.proj.bias"],
    }
    for i in range(DEPTH):
        s, t = f"blocks.{i}.", f"encoder.layer.{i}."
        for k in ("norm1.weight", "norm1.bias", "norm2.weight", "norm2.bias", "mlp.fc1.weight", "mlp.fc1.bias",
                  "mlp.fc2.weight", "mlp.fc2.bias"):
            hf[t + k] = w[s + k]
        hf[t + "layer_scale1.lambda1"] = w[s + "ls1.gamma"]
        hf[t + "layer_scale2.lambda1"] = w[s + "ls2.gamma"]
        hf[t + "attention.output.dense.weight"] = w[s + "attn.proj.weight"]
        hf[t + "attention.output.dense.bias"] = w[s + "attn.proj.bias"]
        for j, part in enumerate(("query", "key", "value")):
            hf[t + f"attention.attention.{part}.weight"] = w[s + "attn.qkv.weight"][j * D:(j + 1) * D].clone()
            hf[t + f"attention.attention.{part}.bias"] = w[s + "attn.qkv.bias"][j * D:(j + 1) * D].clone()
    hf["layernorm.weight"] = w["norm.weight"]
    hf["layernorm.bias"] = w["norm.bias"]
    # Put them in a different order than the hub file, as a real export would.
    return dict(sorted(hf.items()))




def layer_norm(x, w, b):
    mu = x.mean(-1, keepdim=True)
    var = ((x - mu) ** 2).mean(-1, keepdim=True)  # biased
    return (x - mu) / torch.sqrt(var + EPS) * w + b


def pos_embed_for(w, gh, gw):
    pos = w["pos_embed"][0]
    if gh * gw == M * M and gh == gw:
        return pos
    grid = pos[1:].reshape(1, M, M, D).permute(0, 3, 1, 2)
    # dinov2.md §4: scale factors (g + 0.1) / 37, rows first, no antialias.
    g = F.interpolate(grid, scale_factor=((gh + 0.1) / M, (gw + 0.1) / M), mode="bicubic", align_corners=False)
    assert g.shape[-2:] == (gh, gw), g.shape
    return torch.cat([pos[:1], g.permute(0, 2, 3, 1).reshape(gh * gw, D)], 0)


def forward(w, x):
    """x (B,3,H,W) normalised -> dict of x_prenorm and x_norm (all tokens)."""
    B, _, H, W = x.shape
    gh, gw = H // PATCH, W // PATCH
    t = F.conv2d(x, w["patch_embed.proj.weight"], w["patch_embed.proj.bias"], stride=PATCH)
    t = t.flatten(2).transpose(1, 2)  # (B, N, D), token r*gw + c
    t = torch.cat([w["cls_token"].expand(B, -1, -1), t], 1) + pos_embed_for(w, gh, gw)[None]
    T = t.shape[1]
    for i in range(DEPTH):
        p = f"blocks.{i}."
        h = layer_norm(t, w[p + "norm1.weight"], w[p + "norm1.bias"])
        qkv = (h @ w[p + "attn.qkv.weight"].T + w[p + "attn.qkv.bias"]).reshape(B, T, 3, HEADS, D // HEADS)
        q, k, v = qkv.permute(2, 0, 3, 1, 4)  # each (B, heads, T, 64)
        a = torch.softmax((q @ k.transpose(-1, -2)) * (D // HEADS) ** -0.5, dim=-1) @ v
        a = a.transpose(1, 2).reshape(B, T, D)
        t = t + w[p + "ls1.gamma"] * (a @ w[p + "attn.proj.weight"].T + w[p + "attn.proj.bias"])
        h = layer_norm(t, w[p + "norm2.weight"], w[p + "norm2.bias"])
        h = h @ w[p + "mlp.fc1.weight"].T + w[p + "mlp.fc1.bias"]
        h = 0.5 * h * (1.0 + torch.erf(h / math.sqrt(2.0)))
        t = t + w[p + "ls2.gamma"] * (h @ w[p + "mlp.fc2.weight"].T + w[p + "mlp.fc2.bias"])
    return {"prenorm": t, "norm": layer_norm(t, w["norm.weight"], w["norm.bias"])}


def to_map(tokens, gh, gw):
    B = tokens.shape[0]
    return tokens[:, 1:].transpose(1, 2).reshape(B, D, gh, gw)


def test_images(seed, B, H, W):
    """Smooth colour fields plus noise in [0, 1] (float32)."""
    g = torch.Generator().manual_seed(seed)
    low = torch.rand(B, 3, 6, 6, generator=g)
    x = F.interpolate(low, size=(H, W), mode="bilinear", align_corners=False)
    x = x + 0.15 * torch.randn(B, 3, H, W, generator=g)
    return x.clamp(0, 1).float()


def normalise(x01):
    mean = torch.tensor(MEAN, dtype=torch.float32).view(1, 3, 1, 1)
    std = torch.tensor(STD, dtype=torch.float32).view(1, 3, 1, 1)
    return ((x01 - mean) / std).float()


def main():
    out = sys.argv[1]
    os.makedirs(out, exist_ok=True)
    torch.set_num_threads(2)
    w32 = make_weights(20240701)
    save_safetensors(os.path.join(out, "dinov2_hub.safetensors"), w32, {"format": "pt"}, cast_float32=True)
    save_safetensors(os.path.join(out, "dinov2_hf.safetensors"), to_hf(w32), {"format": "pt"}, cast_float32=True)
    w = {k: v.double() for k, v in w32.items()}

    def save(name, t):
        np.save(os.path.join(out, name + ".npy"), t.detach().contiguous().numpy())

    with torch.no_grad():
        for size, B, seed in ((224, 2, 1), (672, 1, 2)):
            g = size // PATCH
            x01 = test_images(seed, B, size, size)
            xn = normalise(x01)  # float32, as the C++ oracle computes it
            save(f"x01_{size}", x01)
            save(f"xn_{size}", xn)
            # 224 in float64 (near-exact values); 672 in float32, which is
            # enough for a 1e-4 check and twice as fast on 2 cores.
            wd, xin = (w, xn.double()) if size == 224 else (w32, xn)
            r = forward(wd, xin)
            save(f"prenorm_{size}", to_map(r["prenorm"], g, g))
            save(f"norm_{size}", to_map(r["norm"], g, g))
            save(f"prenorm_cls_{size}", r["prenorm"][:, 0])
            save(f"norm_cls_{size}", r["norm"][:, 0])
            # float64 (DINOv2 itself resizes in float32, whose rounded sampling
            # coordinates move values by ~1e-6 relative).
            save(f"pos_{size}", pos_embed_for(w, g, g))


if __name__ == "__main__":
    main()
