#!/usr/bin/env python3
"""Writes the seed corpora of the fuzz targets (fuzz/corpus/<target>/), python3
stdlib only: small valid inputs of each format plus a few near misses. Run from
anywhere; rewrites the generated files. oracle_manifest's seeds are not made
here: they are a real cache (`auxft cache-oracle --imgsz 28 --shard-size 1`
on two 20x16 PNGs, cut to one entry), manifest.json + NUL + shard-00000.bin.
serve_request's JPEG and WebP seeds (raw_jpeg.bin, raw_webp_*.bin: the route
byte 0 + a 5x3 image) are cv::imencode output, committed; the seeds derived
from them (EXIF, multipart) are made here.
`make_seeds.py <target> ...` rewrites only those targets' seeds (the .pt seed
is a zip with the current time in it: rewriting it changes its bytes)."""
import io
import json
import pickle
import struct
import sys
import zipfile
import zlib
from pathlib import Path

ROOT = Path(__file__).resolve().parent / "corpus"


def put(target, name, data):
    d = ROOT / target
    d.mkdir(parents=True, exist_ok=True)
    (d / name).write_bytes(data if isinstance(data, bytes) else data.encode())


def safetensors(tensors, metadata=None):
    header, blobs, off = {}, [], 0
    for name, dtype, shape, raw in tensors:
        header[name] = {"dtype": dtype, "shape": shape, "data_offsets": [off, off + len(raw)]}
        blobs.append(raw)
        off += len(raw)
    if metadata is not None:
        header["__metadata__"] = metadata
    h = json.dumps(header, separators=(",", ":")).encode()
    h += b" " * (-len(h) % 8)
    return struct.pack("<Q", len(h)) + h + b"".join(blobs)


def seeds_safetensors():
    f32 = struct.pack("<6f", *range(6))
    put("safetensors", "f32_i64.safetensors", safetensors(
        [("w", "F32", [2, 3], f32), ("n", "I64", [], struct.pack("<q", 7))], {"format": "auxft-weights-1"}))
    put("safetensors", "f16_bf16_f64.safetensors", safetensors(
        [("h", "F16", [2], b"\x00\x3c\x00\xc0"), ("b", "BF16", [1, 2], b"\x80\x3f\x00\x40"),
         ("d", "F64", [1], struct.pack("<d", 2.5))]))
    put("safetensors", "empty.safetensors", safetensors([], {}))
    put("safetensors", "overlap.safetensors", safetensors([("a", "F32", [1], b"\0" * 4)])[:-2])


def seeds_checkpoint_meta():
    names = json.dumps(["person", "car"])
    put("checkpoint_meta", "weights.txt",
        f"format=auxft-weights-1\nauxft.model=yolov8n\nauxft.nc=2\nauxft.names={names}\nauxft.source=test\n")
    put("checkpoint_meta", "trained.txt",
        f"format=auxft-checkpoint-1\nauxft.model=yolov8s\nauxft.nc=2\nauxft.names={names}\nauxft.source=x\n"
        "names=person\ncar\nimgsz=640\nstrides=8,16,32\ntranslator=none\nresample=reference\noracle_cache=\nepoch=3\n")
    put("checkpoint_meta", "frozen.txt",
        "format=auxft-frozen-1\narch=yolov8n\nnc=3\nnames=a\nimgsz=320\nstrides=8,16,32\ntranslator=none\n"
        "resample=reference\noracle=builtin\nsource=/tmp/last.safetensors\nsource_sha256=" + "ab" * 32 + "\n")
    put("checkpoint_meta", "names_object.txt", 'auxft.names={"0": "a", "1": "b"}\nauxft.nc=2\n')


def npy(descr, shape, raw, fortran=False, version=1):
    d = "{'descr': '%s', 'fortran_order': %s, 'shape': %s, }" % (descr, fortran, repr(tuple(shape)))
    pre = 10 if version == 1 else 12
    pad = -(pre + len(d) + 1) % 64
    d = (d + " " * pad + "\n").encode("latin1")
    size = struct.pack("<H", len(d)) if version == 1 else struct.pack("<I", len(d))
    return b"\x93NUMPY" + bytes([version, 0]) + size + d + raw


def seeds_npy():
    put("npy", "f4_2x3.npy", npy("<f4", [2, 3], struct.pack("<6f", *range(6))))
    put("npy", "f8_scalar.npy", npy("<f8", [], struct.pack("<d", 1.5)))
    put("npy", "i8_v2.npy", npy("<i8", [3], struct.pack("<3q", 1, -2, 3), version=2))
    put("npy", "fortran.npy", npy("<f4", [2, 2], b"\0" * 16, fortran=True))


def seeds_openimages_csv():
    head = "ImageID,Source,LabelName,Confidence,XMin,XMax,YMin,YMax,IsOccluded,IsTruncated,IsGroupOf,IsDepiction,IsInside\n"
    put("openimages_csv", "rows.csv", head +
        "000a1249af2bc5f0,xclick,/m/bottle,1,0.1,0.5,0.2,0.9,0,0,0,0,0\n"
        "000a1249af2bc5f0,xclick,/m/mug,1,0.25,0.75,0,1,1,0,0,-1,0\n"
        "000a1249af2bc5f0,xclick,/m/mug,1,0.25,0.75,0,1,1,0,0,-1,0\n"
        "0b1c,xclick,/m/fruit,1,0.0,1.0,0.0,1.0,0,0,0,1,0\n")
    put("openimages_csv", "quoted.csv", head + '"x,1",xclick,/m/bottle,1,"0.1","0.2",0.3,0.4,0,0,0,0,0\n"a""b",x,/m/mug,1,0,1,0,1,0,0,0,0,0\r\n')
    put("openimages_csv", "with_classes.csv", head + "i1,x,/m/z,1,0,1,0,1,0,0,0,0,0\n" +
        "\0LabelName,DisplayName\n/m/z,Mug\n/m/y,\"Bottle\"\n")


def seeds_yolo_labels():
    put("yolo_labels", "boxes.txt", "0 0.5 0.5 0.2 0.3\n3 0.1 0.9 0.05 0.05\r\n\n12 1 1 0 0\n")
    put("yolo_labels", "polygon.txt", "1 0.1 0.1 0.4 0.1 0.4 0.6 0.1 0.6\n")
    put("yolo_labels", "bad.txt", "0 0.5 0.5 0.2\nx 0.5 0.5 0.2 0.2\n-1 0.5 0.5 0.2 0.2\n0 nan 0.5 0.1 0.1\n")


def seeds_data_yaml():
    put("data_yaml", "list.yaml", "path: ds\ntrain: images/train\nval: [images/val, list.txt]\nnames: [person, car]\n")
    put("data_yaml", "map.yaml", "train: a\nval: b\nnames:\n  0: person\n  1: car\n  2: mug\n")
    put("data_yaml", "eval.yaml", "path: .\ntest: images\nnames: [a, b, c]\ncoarse_names: [x, y]\n"
        "fine_names: [a, b, c]\nidmap: {0: 0, 1: 1, 2: 1}\n")
    put("data_yaml", "anchors.yaml", "base: &n [a, b]\nnames: *n\ntrain: ~\n")


def seeds_oracle_shard_header():
    def header(C, h, w, count, first=0):
        entry = 2 * C * h * w
        off = -(-(64 + 24 * count) // 4096) * 4096
        b = b"AUXFTOC1" + struct.pack("<IIIIII", 1, 1, C, h, w, count) + struct.pack("<QQQ", first, entry, off)
        b += bytes(range(8))
        for i in range(count):
            b += struct.pack("<QQII", 1000 + i, 77 + i, i % 2, 0)
        return b + b"\0" * (off - len(b)) + b"\1\2" * (entry * count // 2)
    put("oracle_shard_header", "two_entries.bin", header(2, 2, 3, 2))
    put("oracle_shard_header", "empty.bin", header(4, 1, 1, 0))


def seeds_personalize_store():
    inst = {"name": "my mug", "fine": 0, "coarse": 3, "coarse_name": "mug", "count": 2,
            "enrolled": "2025-01-31T09:12:03Z", "updated": "2025-01-31T09:12:04Z", "mean": [0.5, -1.0, 0.25]}
    store = {"format": "auxft-prototypes-1", "model_sha256": "ab" * 32, "features": "auxft", "pool": "mean",
             "dim": 3, "instances": [inst, dict(inst, name="cup", fine=1, count=1, mean=[0, 0, 1])]}
    put("personalize_store", "two.json", json.dumps(store, indent=1))
    put("personalize_store", "empty.json", json.dumps(dict(store, instances=[], dim=0)))
    old = dict(store)
    old["instances"] = [{k: v for k, v in inst.items() if k not in ("enrolled", "updated")}]
    put("personalize_store", "old.json", json.dumps(old))


def seeds_onnx():
    put("onnx", "meta.txt", b"\x03\x05arch=yolov8n\nnc=2\nnames=a\nb\nimgsz=128\nstrides=8,16,32\n")
    put("onnx", "empty.txt", b"\x00\x00")
    # A hand-made ModelProto: ir_version 7, producer "x", graph {name "g"}, one metadata_props.
    put("onnx", "tiny_model.onnx", b"\x08\x07\x12\x01x\x3a\x03\x12\x01g\x72\x08\x0a\x01k\x12\x03v=1")


class _Tensor:  # pickled as torch._utils._rebuild_tensor_v2(storage, offset, size, stride, grad, hooks)
    pass


def torch_like_pickle(obj_tensors):
    """A protocol-2 pickle of {name: tensor} in torch's layout: tensors are
    _rebuild_tensor_v2 calls on persistent-id storages."""
    buf = io.BytesIO()

    class Storage:
        def __init__(self, key, numel):
            self.key, self.numel = key, numel

    class Rebuild:
        def __init__(self, storage, size):
            self.storage, self.size = storage, size

        def __reduce__(self):
            stride, acc = [], 1
            for d in reversed(self.size):
                stride.insert(0, acc)
                acc *= d
            return (_rebuild_tensor_v2, (self.storage, 0, tuple(self.size), tuple(stride), False, {}))

    class P(pickle.Pickler):
        def persistent_id(self, o):
            if isinstance(o, Storage):
                return ("storage", _FloatStorage, o.key, "cpu", o.numel)
            return None

    P(buf, protocol=2).dump({k: Rebuild(Storage(str(i), n), s) for i, (k, (s, n)) in enumerate(obj_tensors.items())})
    return buf.getvalue()


def _install_fake_torch():
    import types
    torch = types.ModuleType("torch")
    utils = types.ModuleType("torch._utils")
    global _rebuild_tensor_v2, _FloatStorage

    def _rebuild_tensor_v2(*a):
        return None
    _rebuild_tensor_v2.__module__, _rebuild_tensor_v2.__qualname__ = "torch._utils", "_rebuild_tensor_v2"
    utils._rebuild_tensor_v2 = _rebuild_tensor_v2
    _FloatStorage = type("FloatStorage", (), {"__module__": "torch"})
    torch.FloatStorage, torch._utils = _FloatStorage, utils
    sys.modules["torch"], sys.modules["torch._utils"] = torch, utils


def seeds_torch_pickle():
    _install_fake_torch()
    put("torch_pickle", "plain.pkl", pickle.dumps({"a": [1, 2.5, "x", b"y", None, True], "b": (1, {2, 3})}, protocol=2))
    put("torch_pickle", "plain_p4.pkl", pickle.dumps({"nested": [[1], [2, [3]]], "big": 1 << 70}, protocol=4))
    state = {"w": ((2, 3), 6), "b": ((3,), 3)}
    data = torch_like_pickle(state)
    put("torch_pickle", "state_dict.pkl", data)
    zbuf = io.BytesIO()
    with zipfile.ZipFile(zbuf, "w", zipfile.ZIP_STORED) as z:
        z.writestr("m/data.pkl", data)
        z.writestr("m/data/0", struct.pack("<6f", *range(6)))
        z.writestr("m/data/1", struct.pack("<3f", 1, 2, 3))
        z.writestr("m/version", "3\n")
    put("torch_pickle", "state_dict.pt", zbuf.getvalue())


def png(width, height, rgb_rows=None):
    def chunk(kind, body):
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    if rgb_rows is None:  # header only: a claim, no pixels
        return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr)
    raw = b"".join(b"\x00" + row for row in rgb_rows)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b"")


def bmp(width, height):
    row = bytes(range(3 * width)) + b"\x00" * (-3 * width % 4)
    pixels = row * height
    info = struct.pack("<IiiHHIIiiII", 40, width, height, 1, 24, 0, len(pixels), 2835, 2835, 0, 0)
    return b"BM" + struct.pack("<IHHI", 14 + 40 + len(pixels), 0, 0, 14 + 40) + info + pixels


def with_exif_orientation(jpeg, orientation):
    """The JPEG with an APP1 Exif segment (big-endian TIFF, one IFD0 entry: Orientation) after SOI."""
    tiff = b"MM\x00\x2a" + struct.pack(">I", 8) + struct.pack(">H", 1)
    tiff += struct.pack(">HHIHH", 0x0112, 3, 1, orientation, 0) + struct.pack(">I", 0)
    body = b"Exif\x00\x00" + tiff
    return jpeg[:2] + b"\xff\xe1" + struct.pack(">H", len(body) + 2) + body + jpeg[2:]


def seeds_serve_request():
    d = ROOT / "serve_request"
    jpeg = (d / "raw_jpeg.bin").read_bytes()[1:]
    tiny_png = png(4, 3, [b"".join(bytes([40 * x, 80 * y, 200]) for x in range(4)) for y in range(3)])
    gif = (b"GIF89a\x01\x00\x01\x00\x80\x00\x00\x00\x00\x00\xff\xff\xff!\xf9\x04\x01\x00\x00\x00\x00"
           b",\x00\x00\x00\x00\x01\x00\x01\x00\x00\x02\x02D\x01\x00;")
    raw = {"png": tiny_png, "png_huge_claim": png(100000, 100000),
           "png_over_limit": png(300, 300, [bytes(900)] * 300),  # 90000 px: a real image over the target's limit "bmp": bmp(3, 2), "gif": gif,
           "jpeg_exif_rot90": with_exif_orientation(jpeg, 6), "ppm": b"P6\n2 2\n255\n" + bytes(12)}
    for name, data in raw.items():
        put("serve_request", f"raw_{name}.bin", b"\x00" + data)
    form = [b"image", tiny_png, b"box", b"1,0.5,3,2.5", b"name", b"my mug", b"coarse", b"cat"]
    put("serve_request", "form_enroll.bin", b"\x01" + b"\x00".join(form))
    put("serve_request", "form_no_image.bin", b"\x01" + b"\x00".join([b"box", b"1,2,3", b"name", b""]))
    enroll = [{"image_id": "0123456789abcdef", "box": [1, 2, 30.5, 40], "name": "my mug", "coarse": "cat"},
              {"image_id": "x", "box": [0, 0, 1, 1], "name": "Tasse \u00e4\u00f6\u00fc", "coarse": 2},
              {"image_id": "x", "box": [5, 5, 5, 9], "name": " padded", "coarse": None}]
    for i, body in enumerate(enroll):
        put("serve_request", f"enroll_{i}.bin", b"\x02" + json.dumps(body, ensure_ascii=False).encode())
    put("serve_request", "rename.bin", b"\x03" + json.dumps({"to": "new name"}).encode())
    put("serve_request", "rename_bad.bin", b"\x03" + b'{"to": "a/b"}')
    for i, name in enumerate([b"my mug", b"\xc2\x85bell", b"\xed\xa0\x80", b"x" * 65]):
        put("serve_request", f"name_{i}.bin", b"\x04" + name)


if __name__ == "__main__":
    only = set(sys.argv[1:])
    for name, fn in sorted(globals().items()):
        if name.startswith("seeds_") and (not only or name[len("seeds_"):] in only):
            fn()
    total = {d.name: sum(f.stat().st_size for f in d.iterdir()) for d in ROOT.iterdir()}
    for k, v in sorted(total.items()):
        print(f"{k}: {len(list((ROOT / k).iterdir()))} files, {v} bytes")
