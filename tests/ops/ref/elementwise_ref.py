#!/usr/bin/env python3
"""Reference values for tests/ops/elementwise_forward_test.cpp, from torch 1.13 in float64.

Usage: elementwise_ref.py OUT_DIR

Writes, for every case, <name>_x.npy (input), <name>_t.npy (target, losses
only) and <name>_y.npy (reference output, always float64), plus manifest.txt
with one line per case:  name op dtype dim reduction
  op:        gelu silu sigmoid softmax log_softmax bce_with_logits cross_entropy_soft
  dtype:     float32 or float64 (the dtype the C++ side computes in)
  dim:       the softmax / class dim (0 when unused)
  reduction: none mean sum (none for the non-losses)

For float32 cases the inputs are saved as float32 and the reference is torch in
float64 on exactly those values (upcast), so the C++ float32 result is compared
with the exact answer for its own inputs. Logits sit on a grid of 1/64, so
differences such as x - max are exact in float32 and the comparison measures
the kernels, not the rounding of the inputs.

Where torch's own float64 kernel rounds a tail away, the reference is torch
float64 ops in a stable form, checked in main() against the torch function:
  gelu:            0.5 x erfc(-x / sqrt 2) (torch.special.erfc). F.gelu's
                   0.5 x (1 + erf(x / sqrt 2)) cancels for x << 0 (0 below
                   x ~ -8); checked equal to 1e-13 rel for x >= -3.
  bce_with_logits: max(x,0) - x t + log1p(exp(-|x|)) (see bce_ref).
  log_softmax:     (x - m) - log1p(sum of the other terms) (see log_softmax_ref).
"""
import os
import sys

import numpy as np
import torch
import torch.nn.functional as F

GRID = 64.0
rng = np.random.default_rng(20240613)


def on_grid(a):
    return np.round(np.asarray(a, dtype=np.float64) * GRID) / GRID


def gelu_ref(x):
    return 0.5 * x * torch.special.erfc(-x * 0.7071067811865476)


def bce_ref(x, t, reduction):
    # torch 1.13's float64 kernel, (1-t) x + m + log(e^-m + e^(-x-m)), rounds
    # log(1 + tiny) to 0: it gives exactly 0 for x = 50, t = 1 (the loss is
    # log1p(e^-50) = 1.9e-22). The stable form keeps those tails; main()
    # checks it against F.binary_cross_entropy_with_logits to 1e-14 absolute.
    l = x.clamp_min(0) - x * t + torch.log1p(torch.exp(-x.abs()))
    return {"none": l, "mean": l.mean(), "sum": l.sum()}[reduction]


def log_softmax_ref(x, dim):
    # torch.log_softmax computes (x - m) - log(sum exp(x - m)); for a near
    # one-hot row the sum is 1 + tiny and log() rounds the tiny part, so its
    # max element (~ -tiny) carries a relative error of 1e-16 / tiny (up to
    # 7.7e-7 on the std-10 case below, measured against mpmath at 40 digits;
    # this form: 2.3e-16). log1p of the other terms' sum keeps full precision; main() checks this form against torch.log_softmax to
    # 2e-15 (1 + |y|), i.e. rounding.
    m, idx = x.max(dim, keepdim=True)
    e = torch.exp(x - m)
    rest = e.scatter(dim, idx, 0.0).sum(dim, keepdim=True)
    return (x - m) - torch.log1p(rest)


# The activations' inputs: the extremes the brief names (+-50, +-700), the
# neighbourhood of 0, and random grid values.
ACT_X = np.concatenate([
    [-700.0, -50.0, -37.0, -20.0, -10.0, -3.0, -1.0, -0.5, -1 / 64, 0.0, 1 / 64, 0.5, 1.0, 3.0, 10.0,
     20.0, 50.0, 700.0],
    on_grid(rng.uniform(-8.0, 8.0, 46)),
]).reshape(8, 8)

ACTIVATIONS = {
    "gelu": gelu_ref,
    "silu": F.silu,
    "sigmoid": torch.sigmoid,
}


def save_case(out_dir, manifest, name, op, dtype, dim, reduction, x, y, t=None):
    np_dtype = np.float32 if dtype == "float32" else np.float64
    # np.asarray(order="C"), not np.ascontiguousarray, which turns 0-d into 1-d.
    np.save(os.path.join(out_dir, f"{name}_x.npy"), np.asarray(x, dtype=np_dtype, order="C"))
    if t is not None:
        np.save(os.path.join(out_dir, f"{name}_t.npy"), np.asarray(t, dtype=np_dtype, order="C"))
    np.save(os.path.join(out_dir, f"{name}_y.npy"), np.asarray(y, dtype=np.float64, order="C"))
    manifest.append(f"{name} {op} {dtype} {dim} {reduction}")


def as_input(a, dtype):
    """The values the C++ side sees, and their float64 upcast for torch."""
    a = np.asarray(a, dtype=np.float32 if dtype == "float32" else np.float64)
    return a, torch.from_numpy(a.astype(np.float64))


def main(out_dir):
    os.makedirs(out_dir, exist_ok=True)
    manifest = []

    # F.gelu agrees with the erfc form where its own formula is accurate.
    xs = torch.linspace(-3.0, 8.0, 1001, dtype=torch.float64)
    g, r = F.gelu(xs), gelu_ref(xs)
    assert torch.all((g - r).abs() <= 1e-13 * r.abs() + 1e-300), "F.gelu differs from the erfc form"

    xs = torch.linspace(-60.0, 60.0, 2001, dtype=torch.float64)
    for tv in (0.0, 0.3, 0.5, 1.0):
        ts = torch.full_like(xs, tv)
        d = (F.binary_cross_entropy_with_logits(xs, ts, reduction="none") - bce_ref(xs, ts, "none")).abs()
        assert torch.all(d <= 1e-14 * (1 + xs.abs())), "F.binary_cross_entropy_with_logits differs from the stable form"

    xs = torch.from_numpy(on_grid(rng.normal(0.0, 10.0, (50, 6))))
    for dim in (0, 1):
        y = torch.log_softmax(xs, dim)
        assert torch.all((y - log_softmax_ref(xs, dim)).abs() <= 2e-15 * (1 + y.abs())), \
            "torch.log_softmax differs from the log1p form"

    for dtype in ("float64", "float32"):
        for op, fn in ACTIVATIONS.items():
            x, xt = as_input(ACT_X, dtype)
            save_case(out_dir, manifest, f"{op}_{dtype}", op, dtype, 0, "none", x, fn(xt).numpy())

        # softmax / log_softmax along every dim of (2, 3, 4, 5). Offsets of
        # +-700 check the max subtraction (exp(700) overflows float32 and
        # nearly float64); std 10 on dim 3 gives tiny but normal probabilities.
        base = rng.normal(0.0, 2.0, (2, 3, 4, 5))
        for op in ("softmax", "log_softmax"):
            for dim, offset, scale in ((0, 0.0, 1.0), (1, 700.0, 1.0), (2, -700.0, 1.0), (3, 0.0, 5.0), (-1, 0.0, 1.0)):
                x, xt = as_input(on_grid(base * scale + offset), dtype)
                fn = torch.softmax if op == "softmax" else log_softmax_ref
                save_case(out_dir, manifest, f"{op}_d{dim}_{dtype}", op, dtype, dim, "none", x, fn(xt, dim).numpy())

        # bce_with_logits: extreme logits x every target in {0, .25, .5, .75, 1}.
        logits = np.array([-700.0, -50.0, -20.0, -3.0, -1.0, 0.0, 1.0, 3.0, 20.0, 50.0, 700.0])
        targets = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
        lx, tx = np.meshgrid(logits, targets, indexing="ij")
        for red in ("none", "mean", "sum"):
            x, xt = as_input(lx, dtype)
            t, tt = as_input(tx, dtype)
            y = bce_ref(xt, tt, red)
            save_case(out_dir, manifest, f"bce_{red}_{dtype}", "bce_with_logits", dtype, 0, red, x, y.numpy(), t)

        # cross_entropy_soft: probability targets along the class dim; torch
        # wants the classes on dim 1, so the reference moves them there.
        ce_cases = [("nchw", (3, 5, 2, 2), 1, 0.0), ("rows", (4, 7), -1, 0.0), ("last", (2, 3, 6), 2, 700.0),
                    ("unbatched", (6,), 0, 0.0)]
        for tag, shape, dim, offset in ce_cases:
            xl = on_grid(rng.normal(0.0, 2.0, shape) + offset)
            tl = torch.softmax(torch.from_numpy(rng.normal(0.0, 1.0, shape)), dim).numpy()
            for red in ("none", "mean", "sum"):
                x, xt = as_input(xl, dtype)
                t, tt = as_input(tl, dtype)
                nd = xt.dim()
                d = dim % nd
                if nd == 1:
                    y = F.cross_entropy(xt, tt, reduction=red)
                else:
                    y = F.cross_entropy(xt.movedim(d, 1), tt.movedim(d, 1), reduction=red)
                save_case(out_dir, manifest, f"ce_{tag}_{red}_{dtype}", "cross_entropy_soft", dtype, dim, red, x,
                          y.numpy(), t)

    with open(os.path.join(out_dir, "manifest.txt"), "w") as f:
        f.write("\n".join(manifest) + "\n")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: elementwise_ref.py OUT_DIR")
    main(sys.argv[1])
