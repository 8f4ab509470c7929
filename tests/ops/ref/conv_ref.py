#!/usr/bin/env python3
"""Reference outputs for tests/ops/conv2d_forward_test.cpp, from torch 1.13 in float64.

Usage: conv_ref.py <out_dir>

Writes seeded inputs and torch's outputs as .npy files (float64) and a manifest,
<out_dir>/cases.txt, one case per line:
  conv <name> N C H W OC KH KW SH SW PH PW has_bias   files <name>_{x,w,b,y}.npy
  pool <name> N C H W KH KW SH SW PH PW               files <name>_{x,y}.npy
  pooltie <name> N C H W KH KW SH SW PH PW            files <name>_{x,g,dx}.npy (x has ties;
                                                       dx = grad of sum(max_pool2d(x) * g))
  matmul <name> ra a0..a(ra-1) rb b0..b(rb-1)         files <name>_{a,b,y}.npy
  upsample <name> N C H W scale                       files <name>_{x,y}.npy
"""
import os
import sys

import numpy as np
import torch
import torch.nn.functional as F

CONV = [
    # name, N, C, H, W, OC, KH, KW, SH, SW, PH, PW, bias
    ("yolo_k3s2_16_32_40", 1, 16, 40, 40, 32, 3, 3, 2, 2, 1, 1, 0),   # YOLO downsample
    ("translator_64_384_21", 1, 64, 21, 21, 384, 3, 3, 1, 1, 1, 1, 0),     # AuXFT translator
    ("patch_k14s14_3_8_56", 2, 3, 56, 56, 8, 14, 14, 14, 14, 0, 0, 1),     # DINOv2 patch embed
    ("c2f_1x1_odd", 2, 7, 9, 11, 5, 1, 1, 1, 1, 0, 0, 1),
    ("k5p2_odd", 2, 5, 13, 10, 7, 5, 5, 1, 1, 2, 2, 1),
    ("asym_k3x2_s2x1_p1x0", 3, 3, 17, 12, 6, 3, 2, 2, 1, 1, 0, 1),
    ("bottleneck_256_21", 2, 256, 21, 21, 256, 3, 3, 1, 1, 1, 1, 0),
    ("stem_tiles_3_16", 2, 3, 67, 61, 16, 3, 3, 2, 2, 1, 1, 1),
    ("k1s2_p1", 1, 6, 10, 9, 4, 1, 1, 2, 2, 1, 1, 0),
    # The direct forward's corners (every conv above but c2f_1x1_odd runs
    # direct too): output channels not a multiple of 8, widths not a multiple
    # of 32, strides 1-3, padding wider than the kernel, an image narrower
    # than the stride, many channels in few bands, and a stem large enough to
    # split into several row bands.
    ("direct_s1_oc13", 2, 2, 19, 45, 13, 3, 3, 1, 1, 1, 1, 1),
    ("direct_s3_p2", 1, 3, 23, 29, 9, 3, 3, 3, 3, 2, 2, 1),
    ("direct_k5x2_p0x3", 1, 1, 12, 9, 17, 5, 2, 1, 2, 0, 3, 0),
    ("direct_w1", 2, 2, 5, 1, 3, 3, 3, 2, 2, 1, 1, 1),
    ("direct_c45_oc19", 1, 45, 11, 70, 19, 3, 3, 1, 1, 1, 1, 1),
    ("stem_bands_3_16", 1, 3, 130, 262, 16, 3, 3, 2, 2, 1, 1, 1),
]
POOL = [
    # name, N, C, H, W, KH, KW, SH, SW, PH, PW
    ("sppf_k5s1p2", 2, 8, 21, 21, 5, 5, 1, 1, 2, 2),
    ("k3s2p1", 2, 3, 13, 16, 3, 3, 2, 2, 1, 1),
    ("k2s2_odd", 1, 4, 9, 7, 2, 2, 2, 2, 0, 0),
    ("asym_k3x2_s1x2_p1x1", 1, 3, 8, 11, 3, 2, 1, 2, 1, 1),
    ("asym_k3x4_s1_p1x2", 2, 3, 8, 11, 3, 4, 1, 1, 1, 2),
]
MATMUL = [
    ("attn_bhtd", (2, 3, 7, 5), (2, 3, 5, 7)),
    ("linear_btk_kn", (3, 10, 33), (33, 17)),
    ("bcast_lhs", (6, 4), (2, 3, 4, 9)),
    ("bcast_both", (2, 1, 5, 8), (1, 3, 8, 6)),
    ("big_2d", (130, 257), (257, 70)),
]
UPSAMPLE = [("x2", 2, 3, 5, 7, 2), ("x3", 1, 2, 4, 3, 3)]


def main():
    out = sys.argv[1]
    os.makedirs(out, exist_ok=True)
    rng = np.random.default_rng(20240613)
    lines = []

    def save(name, **arrays):
        for k, v in arrays.items():
            np.save(os.path.join(out, f"{name}_{k}.npy"), np.ascontiguousarray(v, dtype=np.float64))

    def t(a):
        return torch.from_numpy(a)

    with torch.no_grad():
        for (name, n, c, h, w, oc, kh, kw, sh, sw, ph, pw, bias) in CONV:
            x = rng.standard_normal((n, c, h, w))
            wt = rng.standard_normal((oc, c, kh, kw)) / np.sqrt(c * kh * kw)
            b = rng.standard_normal(oc)
            y = F.conv2d(t(x), t(wt), t(b) if bias else None, stride=(sh, sw), padding=(ph, pw)).numpy()
            save(name, x=x, w=wt, b=b, y=y)
            lines.append(f"conv {name} {n} {c} {h} {w} {oc} {kh} {kw} {sh} {sw} {ph} {pw} {bias}")
        for (name, n, c, h, w, kh, kw, sh, sw, ph, pw) in POOL:
            x = rng.standard_normal((n, c, h, w))
            y = F.max_pool2d(t(x), (kh, kw), (sh, sw), (ph, pw)).numpy()
            save(name, x=x, y=y)
            lines.append(f"pool {name} {n} {c} {h} {w} {kh} {kw} {sh} {sw} {ph} {pw}")
    # Ties: small integers, so most windows hold several equal maxima; the
    # neginf_ cases make most entries -inf, so some windows are all -inf
    # (torch then picks the window's first in-image tap).
    NEGINF = [("neginf_k5s1p2", 1, 2, 6, 7, 5, 5, 1, 1, 2, 2), ("neginf_k3s2p1", 1, 2, 7, 6, 3, 3, 2, 2, 1, 1)]
    for (name, n, c, h, w, kh, kw, sh, sw, ph, pw) in POOL + NEGINF:
        xv = rng.integers(0, 3, (n, c, h, w)).astype(np.float64)
        if name.startswith("neginf"):
            xv[rng.random(xv.shape) < 0.85] = -np.inf
        x = t(xv).requires_grad_()
        y = F.max_pool2d(x, (kh, kw), (sh, sw), (ph, pw))
        g = torch.from_numpy(rng.standard_normal(tuple(y.shape)))
        (y * g).sum().backward()
        save("tie_" + name, x=x.detach().numpy(), g=g.numpy(), dx=x.grad.numpy())
        lines.append(f"pooltie tie_{name} {n} {c} {h} {w} {kh} {kw} {sh} {sw} {ph} {pw}")
    with torch.no_grad():
        for (name, sa, sb) in MATMUL:
            a = rng.standard_normal(sa)
            b = rng.standard_normal(sb)
            y = torch.matmul(t(a), t(b)).numpy()
            save(name, a=a, b=b, y=y)
            lines.append(f"matmul {name} {len(sa)} {' '.join(map(str, sa))} {len(sb)} {' '.join(map(str, sb))}")
        for (name, n, c, h, w, s) in UPSAMPLE:
            x = rng.standard_normal((n, c, h, w))
            y = F.interpolate(t(x), scale_factor=s, mode="nearest").numpy()
            save("up_" + name, x=x, y=y)
            lines.append(f"upsample up_{name} {n} {c} {h} {w} {s}")
    with open(os.path.join(out, "cases.txt"), "w") as f:
        f.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
