"""Writing safetensors files from Python without the safetensors package:
u64 little-endian header length, JSON header (padded with spaces to a
multiple of 8), raw little-endian data; written to PATH.tmp, fsynced, then
renamed. Shared by scripts/convert_*.py and the test reference scripts."""
import json
import os
import struct

import numpy as np

_DTYPES = {np.dtype("float32"): "F32", np.dtype("float64"): "F64", np.dtype("int64"): "I64"}


def save_safetensors(path, tensors, metadata=None, cast_float32=False):
    """tensors: name -> torch tensor or numpy array, written in that order.
    cast_float32: store every floating tensor as F32 (the converters' choice)."""
    header, blobs, offset = {}, [], 0
    if metadata:
        header["__metadata__"] = {k: str(v) for k, v in metadata.items()}
    for name, t in tensors.items():
        a = t.detach().cpu().contiguous().numpy() if hasattr(t, "detach") else np.ascontiguousarray(t)
        if cast_float32 and a.dtype.kind == "f":
            a = a.astype(np.float32)
        dt = _DTYPES.get(a.dtype)
        if dt is None:
            raise SystemExit(f"{name}: unsupported dtype {a.dtype}")
        b = a.astype(a.dtype.newbyteorder("<"), copy=False).tobytes()
        header[name] = {"dtype": dt, "shape": list(a.shape), "data_offsets": [offset, offset + len(b)]}
        blobs.append(b)
        offset += len(b)
    h = json.dumps(header, separators=(",", ":")).encode()
    h += b" " * ((8 - len(h) % 8) % 8)
    tmp = path + ".tmp"
    with open(tmp, "wb") as f:
        f.write(struct.pack("<Q", len(h)))
        f.write(h)
        for b in blobs:
            f.write(b)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
