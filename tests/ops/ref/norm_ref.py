#!/usr/bin/env python3
"""Reference values for tests/ops/norm_forward_test.cpp, from torch 1.13 in float64.

Usage: norm_ref.py <dir>   writes <case>_<name>.npy files into <dir>.

Inputs come from numpy (fixed seed); every reference is computed by torch in
float64. For the float32 cases the inputs are saved as float32 and the
reference is computed from exactly those float32 values (upcast), so the C++
float32 result is compared with the exact answer for its own inputs.
Cases:
  bn_train_f64, bn_train_f32, bn_train_noaffine_f64: F.batch_norm(training=True,
      momentum=0.03, eps=1e-3) -> out and the updated running_mean/var
  bn_eval_f64, bn_eval_f32: F.batch_norm(training=False, eps=1e-3)
  ln_f64 (D=384, eps 1e-6, DINOv2), ln_f32, ln_noaffine_f64 (eps 1e-5): F.layer_norm
  gather_d0/d1/d2: torch.gather;  isel_d0/d1: torch.index_select
  cat: torch.cat; chunk: torch.chunk (pieces saved as chunk_out0..)
"""
import os
import sys

import numpy as np
import torch
import torch.nn.functional as F

MOMENTUM, BN_EPS = 0.03, 1e-3


def save(d, case, **arrays):
    for name, a in arrays.items():
        if isinstance(a, torch.Tensor):
            a = a.detach().numpy()
        np.save(os.path.join(d, f"{case}_{name}.npy"), np.ascontiguousarray(a))


def t64(a):
    return torch.from_numpy(np.asarray(a, dtype=np.float64))


def bn_train(d, case, x, w, b, rm, rv):
    rm_t, rv_t = t64(rm).clone(), t64(rv).clone()
    out = F.batch_norm(t64(x), rm_t, rv_t, None if w is None else t64(w), None if b is None else t64(b),
                       training=True, momentum=MOMENTUM, eps=BN_EPS)
    arrays = dict(x=x, rm=rm, rv=rv, out=out, rm_new=rm_t, rv_new=rv_t)
    if w is not None:
        arrays.update(w=w, b=b)
    save(d, case, **arrays)


def bn_eval(d, case, x, w, b, rm, rv):
    out = F.batch_norm(t64(x), t64(rm), t64(rv), t64(w), t64(b), training=False, momentum=MOMENTUM, eps=BN_EPS)
    save(d, case, x=x, w=w, b=b, rm=rm, rv=rv, out=out)


def main():
    d = sys.argv[1]
    os.makedirs(d, exist_ok=True)
    rng = np.random.default_rng(20240611)

    # batch_norm2d: mean far from 0 (3 +- 2), odd spatial sizes.
    x = 3.0 + 2.0 * rng.standard_normal((2, 3, 5, 7))
    w, b = 0.5 + rng.random(3), rng.standard_normal(3)
    rm, rv = 0.1 * rng.standard_normal(3), 1.0 + rng.random(3)
    bn_train(d, "bn_train_f64", x, w, b, rm, rv)
    bn_eval(d, "bn_eval_f64", x, w, b, rm, rv)
    f32 = lambda a: np.asarray(a, dtype=np.float32)
    bn_train(d, "bn_train_f32", f32(x), f32(w), f32(b), f32(rm), f32(rv))
    bn_eval(d, "bn_eval_f32", f32(x), f32(w), f32(b), f32(rm), f32(rv))
    x2 = rng.standard_normal((3, 4, 1, 5))
    bn_train(d, "bn_train_noaffine_f64", x2, None, None, np.zeros(4), np.ones(4))

    # layer_norm: DINOv2 width and eps; float32; no affine.
    x = rng.standard_normal((3, 4, 384)) * 1.5 + 0.3
    w, b = 0.5 + rng.random(384), rng.standard_normal(384)
    save(d, "ln_f64", x=x, w=w, b=b, out=F.layer_norm(t64(x), (384,), t64(w), t64(b), eps=1e-6))
    x, w, b = f32(x[0]), f32(w), f32(b)
    save(d, "ln_f32", x=x, w=w, b=b, out=F.layer_norm(t64(x), (384,), t64(w), t64(b), eps=1e-6))
    x = rng.standard_normal((2, 7))
    save(d, "ln_noaffine_f64", x=x, out=F.layer_norm(t64(x), (7,), eps=1e-5))

    # gather along each dim of a (3,4,5) tensor, index smaller outside dim, repeats.
    x = rng.standard_normal((3, 4, 5))
    for dim, ishape in enumerate([(5, 2, 3), (2, 6, 5), (3, 1, 7)]):
        idx = rng.integers(0, x.shape[dim], size=ishape).astype(np.int64)
        save(d, f"gather_d{dim}", x=x, index=idx, out=torch.gather(t64(x), dim, torch.from_numpy(idx)))
    x = rng.standard_normal((4, 5, 3))
    for dim, idx in [(0, [3, 3, 0]), (1, [4, 0, 0, 2, 1, 4])]:
        idx = np.asarray(idx, dtype=np.int64)
        save(d, f"isel_d{dim}", x=x, index=idx, out=torch.index_select(t64(x), dim, torch.from_numpy(idx)))

    # concat and chunk.
    a, c = rng.standard_normal((2, 3, 4)), rng.standard_normal((2, 1, 4))
    save(d, "cat", a=a, c=c, out=torch.cat([t64(a), t64(c)], 1))
    x = rng.standard_normal((2, 5, 3))
    pieces = torch.chunk(t64(x), 3, 1)
    save(d, "chunk", x=x, **{f"out{k}": p for k, p in enumerate(pieces)})


if __name__ == "__main__":
    main()
