"""Writes the handcrafted weights files of tests/data/bad_weights/ (python3 standard library only).

One malformed safetensors file per reader error, named after the defect, plus good.safetensors (a valid
file the defects are derived from) and model_mismatch.safetensors (valid, but not the model test_io_weights
builds). Deterministic: run `python3 tests/data/bad_weights/make_bad_weights.py` from the repository root.
tests/test_io_weights.cpp checks the reader's message for every file."""
import json
import os
import struct

OUT = os.path.dirname(os.path.abspath(__file__))


def f32(values):
    return b"".join(struct.pack("<f", v) for v in values)


def raw(header, data=b"", pad=True, length=None):
    """header: a dict (dumped compactly) or bytes used verbatim; length overrides the length field."""
    h = header if isinstance(header, bytes) else json.dumps(header, separators=(",", ":")).encode()
    if pad:
        h += b" " * ((8 - len(h) % 8) % 8)
    return struct.pack("<Q", len(h) if length is None else length) + h + data


def entry(dtype, shape, begin, end):
    return {"dtype": dtype, "shape": shape, "data_offsets": [begin, end]}


W = f32([1, 2, 3, 4, 5, 6])  # 24 bytes: w [2, 3]
B = f32([0.5, -0.5])          # 8 bytes:  b [2]
GOOD = {"w": entry("F32", [2, 3], 0, 24), "b": entry("F32", [2], 24, 32),
        "__metadata__": {"format": "sparsepose", "format_version": "1", "config": "{}"}}

files = {
    "good": raw(GOOD, W + B),
    "too_short": b"\x10\x00\x00\x00\x00",
    "header_over_limit": struct.pack("<Q", 200_000_000) + b"{}      ",
    "header_past_end": raw(GOOD, W + B, length=4096),
    "header_not_json": raw(b'{"w": {"dtype": "F32", "shape": [2, 3], ', W),
    "header_not_object": raw(b"[1, 2, 3]", W),
    "duplicate_name": raw(b'{"w":{"dtype":"F32","shape":[2,3],"data_offsets":[0,24]},'
                          b'"w":{"dtype":"F32","shape":[2],"data_offsets":[24,32]}}', W + B),
    "unknown_dtype": raw({"w": entry("Q4_K", [2, 3], 0, 24)}, W),
    "shape_overflow": raw({"w": entry("F32", [4294967296, 4294967296, 4], 0, 24)}, W),
    "size_mismatch": raw({"w": entry("F32", [2, 3], 0, 20), "b": entry("F32", [3], 20, 32)}, W + B),
    "overlap": raw({"w": entry("F32", [2, 3], 0, 24), "b": entry("F32", [2], 16, 24)}, W + B),
    "hole": raw({"w": entry("F32", [2, 3], 0, 24), "b": entry("F32", [2], 28, 36)}, W + B + b"\0" * 4),
    "data_past_end": raw({"w": entry("F32", [2, 3], 0, 24), "b": entry("F32", [2], 24, 32)}, W + B[:4]),
    "trailing_bytes": raw({"w": entry("F32", [2, 3], 0, 24)}, W + b"\0" * 8),
    "metadata_not_string": raw({"w": entry("F32", [2, 3], 0, 24), "__metadata__": {"format": "sparsepose", "layers": 8}}, W),
    "bad_offsets": raw({"w": entry("F32", [2, 3], 24, 0)}, W),
    "negative_dim": raw({"w": entry("F32", [-2, 3], 0, 24)}, W),
    # Valid file, wrong model: 'b' is missing, 'extra' unexpected, 'w' mis-shaped ([3, 2] instead of [2, 3]).
    "model_mismatch": raw({"w": entry("F32", [3, 2], 0, 24), "extra": entry("F32", [2], 24, 32)}, W + B),
    # Valid file whose format_version is from the future.
    "future_version": raw({"w": entry("F32", [2, 3], 0, 24), "b": entry("F32", [2], 24, 32),
                           "__metadata__": {"format": "sparsepose", "format_version": "99", "config": "{}"}}, W + B),
    # Valid file with a NaN weight.
    "nan_value": raw({"w": entry("F32", [2, 3], 0, 24), "b": entry("F32", [2], 24, 32)}, W + f32([float("nan"), 0.0])),
}

for name, data in sorted(files.items()):
    with open(os.path.join(OUT, name + ".safetensors"), "wb") as f:
        f.write(data)
print(len(files), "files written to", OUT)
