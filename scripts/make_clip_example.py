#!/usr/bin/env python3
"""Writes data/clip_example.safetensors: an EXAMPLE of the CLIP targets file format
(docs/clip_embeddings.md) made of RANDOM unit vectors, not CLIP embeddings.

16-d rows (the latent width of configs/tiny.json), text and image, for windows of the first four
training sequences of data/splits/default.json ending at frames 11, 29 and 47. Standard library only;
deterministic (random.Random(5)). Usage: scripts/make_clip_example.py [REPO_ROOT]
"""
import json
import math
import os
import random
import struct
import sys

root = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
split = json.load(open(os.path.join(root, "data", "splits", "default.json")))
sequences = split["train"][:4]
ends = [11, 29, 47]
dim = 16
rng = random.Random(5)

windows = [{"sequence": s, "end": e} for s in sequences for e in ends]


def unit_rows(n):
    rows = []
    for _ in range(n):
        v = [rng.gauss(0.0, 1.0) for _ in range(dim)]
        norm = math.sqrt(sum(x * x for x in v))
        rows.append([x / norm for x in v])
    return rows


tensors = {"image": unit_rows(len(windows)), "text": unit_rows(len(windows))}
metadata = {
    "format": "sparsepose-clip",
    "format_version": "1",
    "source": "RANDOM unit vectors (Python random.Random(5).gauss, normalised), NOT CLIP embeddings: "
              "an example of the file format only (scripts/make_clip_example.py)",
    "windows": json.dumps(windows, separators=(",", ":")),
}
header = {"__metadata__": metadata}
data = b""
for name in sorted(tensors):
    rows = tensors[name]
    raw = b"".join(struct.pack("<%df" % dim, *r) for r in rows)
    header[name] = {"dtype": "F32", "shape": [len(rows), dim], "data_offsets": [len(data), len(data) + len(raw)]}
    data += raw
h = json.dumps(header, separators=(",", ":")).encode()
h += b" " * ((8 - len(h) % 8) % 8)
out = os.path.join(root, "data", "clip_example.safetensors")
with open(out, "wb") as f:
    f.write(struct.pack("<Q", len(h)) + h + data)
print("wrote", out, len(windows), "windows,", dim, "dims")
