#!/usr/bin/env python3
"""Copies a small, fixed subset of the forward-kinematics ground truth into tests/data (stdlib only).

    python3 tests/data/make_fk_truth_subset.py DATA_DIR     # from the repository root

DATA_DIR holds the full ground truth (DATA_DIR/fk_truth/<seq>/<case>/, not part of the repository). Writes, for FRAMES = 16 consecutive ground-truth frames
starting at FIRST = 100 of each sequence (CMU_01_01, amass_sample, sup_walking) and each case
(neutral_beta0, male_beta0, gender_betas):
  tests/data/fk_truth/<seq>/<case>/{root_orient,pose_body,trans,joints_22,global_rotmats_22}.npy
      rows FIRST .. FIRST+15 of the shared arrays
  tests/data/fk_truth/<seq>/<case>/{betas,rest_joints_22}.npy   whole
  tests/data/fk_truth/<seq>/male_beta0/avatarposer_input54.npy
      rows FIRST .. FIRST+14 of the shared array, i.e. the features of frames FIRST+1 .. FIRST+15
      (the shared array starts at frame 1)
(The AMASS source files themselves are bundled in data/amass_smplh/.)
The npy files are rewritten with numpy's v1.0 header layout; the data bytes are copied unchanged.
"""
import ast
import os
import struct
import sys

ROOT = os.path.dirname(os.path.abspath(__file__))
FIRST = 100
FRAMES = 16
SEQUENCES = {
    # name: (source AMASS file, ground-truth stride in source frames)
    "CMU_01_01": ("skel__CMU_01_01.npz", 2),
    "amass_sample": ("nghorbani-amass__amass_sample.npz", 2),
    "sup_walking": ("sup__walking_poses__810f4b68.npz", 1),
}
CASES = ["neutral_beta0", "male_beta0", "gender_betas"]
PER_FRAME = ["root_orient", "pose_body", "trans", "joints_22", "global_rotmats_22"]
WHOLE = ["betas", "rest_joints_22"]


def parse_npy(b):
    assert b[:6] == b"\x93NUMPY", "not an npy"
    if b[6] == 1:
        hl, off = struct.unpack("<H", b[8:10])[0], 10
    else:
        hl, off = struct.unpack("<I", b[8:12])[0], 12
    h = ast.literal_eval(b[off:off + hl].decode("latin1"))
    assert not h["fortran_order"]
    return h["descr"], tuple(h["shape"]), b[off + hl:]


def itemsize(descr):
    return int(descr[2:]) * (4 if descr[1] == "U" else 1)


def encode_npy(descr, shape, data):
    shape_s = "(" + ", ".join(str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"
    h = "{'descr': '%s', 'fortran_order': False, 'shape': %s, }" % (descr, shape_s)
    h += " " * ((64 - (10 + len(h) + 1) % 64) % 64) + "\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(h)) + h.encode("latin1") + data


def rows(b, first, count, stride=1):
    descr, shape, data = parse_npy(b)
    row = itemsize(descr)
    for s in shape[1:]:
        row *= s
    assert first + (count - 1) * stride < shape[0], (shape, first, count)
    out = b"".join(data[(first + k * stride) * row:(first + k * stride + 1) * row] for k in range(count))
    return encode_npy(descr, (count,) + shape[1:], out)


def main():
    if len(sys.argv) < 2:
        sys.exit("usage: python3 tests/data/make_fk_truth_subset.py DATA_DIR")
    shared = sys.argv[1]
    for seq, (src, stride) in SEQUENCES.items():
        for case in CASES:
            sdir = os.path.join(shared, "fk_truth", seq, case)
            odir = os.path.join(ROOT, "fk_truth", seq, case)
            os.makedirs(odir, exist_ok=True)
            for name in PER_FRAME:
                with open(os.path.join(sdir, name + ".npy"), "rb") as f:
                    b = f.read()
                with open(os.path.join(odir, name + ".npy"), "wb") as f:
                    f.write(rows(b, FIRST, FRAMES))
            for name in WHOLE:
                with open(os.path.join(sdir, name + ".npy"), "rb") as f:
                    descr, shape, data = parse_npy(f.read())
                with open(os.path.join(odir, name + ".npy"), "wb") as f:
                    f.write(encode_npy(descr, shape, data))
            if case == "male_beta0":
                with open(os.path.join(sdir, "avatarposer_input54.npy"), "rb") as f:
                    b = f.read()
                with open(os.path.join(odir, "avatarposer_input54.npy"), "wb") as f:
                    f.write(rows(b, FIRST, FRAMES - 1))
    print("wrote tests/data/fk_truth")


if __name__ == "__main__":
    main()
