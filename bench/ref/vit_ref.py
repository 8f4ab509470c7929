#!/usr/bin/env python3
"""PyTorch side of bench/bench_oracle.cpp: the forward of a torch ViT-S/14 of
DINOv2's shapes (dinov2_vits14, shared/spec/dinov2.md), written with torch's
own fastest modules, not the float64 parity model of tests/nn/ref/dinov2_ref.py:

  patch conv 14/14 -> 384 (nn.Conv2d), cls token, positional embedding
  interpolated bicubically from 37x37 to the grid on every forward (scale
  factor (g + 0.1)/37, as DINOv2 and nn/dinov2.cpp do: the same work on both
  sides), 12 pre-norm blocks (nn.LayerNorm eps 1e-6, qkv nn.Linear 384 -> 1152,
  6 heads of 64, proj, LayerScale, fc1 1536, exact erf GELU (F.gelu), fc2,
  LayerScale), final nn.LayerNorm.

Attention (torch 1.13 has no F.scaled_dot_product_attention):
  matmul  (q * scale) @ k^T, softmax(-1), @ v: DINOv2's own fallback without
          xformers; materialises the (B, 6, T, T) scores (127.5 MB per image at 672).
  baddbmm the scores as one baddbmm(alpha = scale) over (B*6) heads, softmax, bmm.
  native  torch._native_multi_head_attention (what nn.MultiheadAttention's
          inference fast path calls; qkv and proj included).
The three measured within noise of each other on the 2-core dev machine
(one block at 672, 1 and 2 threads: medians within 5 %, no order stable
across runs), so the default, auto, times one block with each (best of 3,
after a warm-up) and runs the model with the fastest on this machine.

Protocol (as train_step_ref.py): torch.set_num_threads(n), no_grad, eval,
one warm-up forward, then the median of --iters; prints one JSON line:
ms per image, peak resident memory, the attention used.

Usage: vit_ref.py [--threads N] [--imgsz 672] [--batch 1] [--iters 3]
                  [--attn auto|matmul|baddbmm|native] [--check]"""
import argparse
import json
import resource
import time

import torch
import torch.nn.functional as F
from torch import nn

D, DEPTH, HEADS, HIDDEN, PATCH, M = 384, 12, 6, 1536, 14, 37
EPS = 1e-6


class Block(nn.Module):
    def __init__(self, attn_mode):
        super().__init__()
        self.attn_mode = attn_mode
        self.norm1, self.norm2 = nn.LayerNorm(D, eps=EPS), nn.LayerNorm(D, eps=EPS)
        self.qkv, self.proj = nn.Linear(D, 3 * D), nn.Linear(D, D)
        self.fc1, self.fc2 = nn.Linear(D, HIDDEN), nn.Linear(HIDDEN, D)
        self.ls1, self.ls2 = nn.Parameter(torch.ones(D)), nn.Parameter(torch.ones(D))

    def attention(self, h):
        B, T, _ = h.shape
        if self.attn_mode == "native":
            return torch._native_multi_head_attention(h, h, h, D, HEADS, self.qkv.weight, self.qkv.bias,
                                                      self.proj.weight, self.proj.bias, None, False)[0]
        scale = (D // HEADS) ** -0.5
        q, k, v = self.qkv(h).reshape(B, T, 3, HEADS, D // HEADS).permute(2, 0, 3, 1, 4)  # (B, heads, T, 64)
        if self.attn_mode == "matmul":
            a = ((q * scale) @ k.transpose(-2, -1)).softmax(-1) @ v
        else:
            q, k, v = (t.reshape(B * HEADS, T, D // HEADS) for t in (q, k, v))
            s = torch.baddbmm(q.new_empty(B * HEADS, T, T), q, k.transpose(-2, -1), beta=0.0, alpha=scale)
            a = torch.bmm(s.softmax(-1), v).reshape(B, HEADS, T, D // HEADS)
        return self.proj(a.transpose(1, 2).reshape(B, T, D))

    def forward(self, x):
        x = x + self.ls1 * self.attention(self.norm1(x))
        return x + self.ls2 * self.fc2(F.gelu(self.fc1(self.norm2(x))))


class ViT(nn.Module):
    def __init__(self, attn_mode):
        super().__init__()
        self.patch = nn.Conv2d(3, D, PATCH, PATCH)
        self.cls_token = nn.Parameter(torch.randn(1, 1, D) * 0.02)
        self.pos_embed = nn.Parameter(torch.randn(1, 1 + M * M, D) * 0.02)
        self.blocks = nn.ModuleList(Block(attn_mode) for _ in range(DEPTH))
        self.norm = nn.LayerNorm(D, eps=EPS)

    def pos_for(self, gh, gw):
        pos = self.pos_embed[0]
        grid = pos[1:].reshape(1, M, M, D).permute(0, 3, 1, 2)
        g = F.interpolate(grid, scale_factor=((gh + 0.1) / M, (gw + 0.1) / M), mode="bicubic", align_corners=False)
        return torch.cat([pos[:1], g.permute(0, 2, 3, 1).reshape(gh * gw, D)], 0)

    def forward(self, x):
        B, _, H, W = x.shape
        t = self.patch(x).flatten(2).transpose(1, 2)  # (B, N, D)
        t = torch.cat([self.cls_token.expand(B, -1, -1), t], 1) + self.pos_for(H // PATCH, W // PATCH)[None]
        for blk in self.blocks:
            t = blk(t)
        return self.norm(t)


MODES = ("matmul", "baddbmm", "native")


def fastest_attention(block, tokens):
    """The attention mode with the least wall time for one block on (B, T, D) tokens, and all the times (ms)."""
    best = {}
    with torch.no_grad():
        for mode in MODES:
            block.attn_mode = mode
            block(tokens)  # warm-up
            runs = []
            for _ in range(3):
                t0 = time.perf_counter()
                block(tokens)
                runs.append((time.perf_counter() - t0) * 1000)
            best[mode] = min(runs)
    return min(best, key=best.get), best


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--imgsz", type=int, default=672)
    ap.add_argument("--batch", type=int, default=1)
    ap.add_argument("--iters", type=int, default=3)
    ap.add_argument("--attn", choices=("auto",) + MODES, default="auto")
    ap.add_argument("--check", action="store_true", help="check that the three attentions agree, then exit")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    model = ViT("matmul" if a.attn == "auto" else a.attn).eval()
    x = torch.randn(a.batch, 3, a.imgsz, a.imgsz)
    attn, block_ms = a.attn, {}
    if a.attn == "auto" and not a.check:
        T = 1 + (a.imgsz // PATCH) ** 2
        attn, block_ms = fastest_attention(model.blocks[0], torch.randn(a.batch, T, D))
        for b in model.blocks:
            b.attn_mode = attn
    if a.check:
        with torch.no_grad():
            outs = {}
            for mode in MODES:
                for b in model.blocks:
                    b.attn_mode = mode
                outs[mode] = model(x)
        err = {m: float((o - outs["matmul"]).abs().max()) for m, o in outs.items()}
        print(json.dumps({"max_abs_diff_vs_matmul": err}), flush=True)
        return

    def forward():
        with torch.no_grad():
            model(x)

    forward()  # warm-up
    times = []
    for _ in range(a.iters):
        t0 = time.perf_counter()
        forward()
        times.append((time.perf_counter() - t0) * 1000)
    ms = sorted(times)[len(times) // 2] / a.batch
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(json.dumps({"ms_per_image": ms, "peak_rss_mb": peak_mb, "attn": attn, "block_ms": block_ms}), flush=True)


if __name__ == "__main__":
    main()
