#!/usr/bin/env python3
"""Writes the handcrafted seeds of the fuzz corpora (tests/fuzz/corpus/<reader>/) that cannot be copied from
tests/data: small AMASS / MoSh archives, prediction files, prepared datasets, device CSVs, configs,
splits, manifests and logs, each valid or broken in one documented way. Plain Python (no numpy):
.npy written by hand (format 1.0), archives with zipfile (stored), the dataset with zlib's CRC-32.

    python3 scripts/make_fuzz_corpus.py            # from the repository root; rewrites the seed files
"""
import io
import json
import math
import os
import shutil
import struct
import zipfile
import zlib

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
CORPUS = os.path.join(ROOT, "tests", "fuzz", "corpus")


def npy(dtype, shape, values):
    """Bytes of a .npy file: dtype '<f8' / '<f4' / '<i8' / '<U..' / '|S..', C order."""
    header = "{'descr': '%s', 'fortran_order': False, 'shape': (%s), }" % (
        dtype, "".join("%d," % s for s in shape) if len(shape) == 1 else ", ".join(str(s) for s in shape))
    pad = 64 - (10 + len(header) + 1) % 64
    header = header + " " * pad + "\n"
    out = b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header.encode("latin1")
    if dtype in ("<f8", "<f4", "<i8"):
        fmt = {"<f8": "<d", "<f4": "<f", "<i8": "<q"}[dtype]
        for v in values:
            out += struct.pack(fmt, v)
    elif dtype.startswith("<U"):
        n = int(dtype[2:])
        for v in values:
            out += v.ljust(n, "\0").encode("utf-32-le")
    elif dtype.startswith("|S"):
        n = int(dtype[2:])
        for v in values:
            out += v.ljust(n, b"\0")
    return out


def npz(arrays):
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as z:
        for name, data in arrays:
            z.writestr(name + ".npy", data)
    return buf.getvalue()


def put(reader, name, data):
    d = os.path.join(CORPUS, reader)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "wb") as f:
        f.write(data if isinstance(data, bytes) else data.encode("utf-8"))


def copy(reader, src, name=None):
    put(reader, name or os.path.basename(src), open(os.path.join(ROOT, src), "rb").read())


def poses(n, width, scale=0.1):
    return [scale * math.sin(0.37 * i) for i in range(n * width)]


def amass_file(n=3, width=156, fps=120.0, pose_values=None, gender="neutral"):
    return npz([("poses", npy("<f8", (n, width), pose_values or poses(n, width))),
                ("trans", npy("<f8", (n, 3), [0.01 * i for i in range(n * 3)])),
                ("betas", npy("<f8", (16,), [0.0] * 16)),
                ("gender", npy("<U%d" % len(gender), (), [gender])),
                ("mocap_framerate", npy("<f8", (), [fps]))])


def mosh_pack():
    total = 5
    return npz([("poses", npy("<f4", (total, 72), poses(total, 72))),
                ("trans", npy("<f4", (total, 3), [0.0] * (total * 3))),
                ("seq_start", npy("<i8", (2,), [0, 2])),
                ("seq_len", npy("<i8", (2,), [2, 3])),
                ("seq_fps", npy("<f8", (2,), [60.0, 90.0])),
                ("seq_betas", npy("<f8", (2, 2), [0.0] * 4)),
                ("seq_gender", npy("|S6", (2,), [b"female", b"male"])),
                ("seq_name", npy("<U3", (2,), ["abc", "xyz"]))])


def csv(rows):
    cols = ["t"] + ["%s_%s" % (d, f) for d in ("head", "left", "right")
                    for f in ("px", "py", "pz", "qx", "qy", "qz", "qw", "tracked")]
    lines = [",".join(cols)]
    for t in rows:
        lines.append(str(t) + ",0,1.6,0,0,0,0,1,1" + ",-0.2,1.2,0.3,0,0,0,1,1" + ",0.2,1.2,0.3,0,0,0,1,0")
    return "\n".join(lines) + "\n"


def dataset(frames=2, nan=False, split_name=None):
    """(dataset.json, sequences.bin) of one sequence, laid out as data/dataset_writer.hpp does."""
    arrays = [("joints", (frames, 22, 3)), ("rot6d", (frames, 22, 6)), ("sparse", (frames, 54)), ("trans", (frames, 3))]
    bin_ = bytearray(b"SPDSBIN\x01" + b"\0" * 56)
    refs, first = {}, len(bin_)
    for name, shape in arrays:
        while len(bin_) % 64:
            bin_ += b"\0"
        refs[name] = {"offset": len(bin_), "shape": list(shape)}
        n = 1
        for s in shape:
            n *= s
        vals = [0.5] * n
        if nan and name == "rot6d":
            vals[3] = float("nan")
        bin_ += struct.pack("<%df" % n, *vals)
    crc = zlib.crc32(bytes(bin_[first:])) & 0xFFFFFFFF
    rec = {"name": "a.npz", "split": "train", "frames": frames, "fps": 30.0, "model": "smplh", "gender": "neutral",
           "betas": [0.0], "source_fps": 120.0, "source_frames": frames * 4, "crc32": crc, "arrays": refs}
    index = {"format": "sparsepose-dataset", "version": 1, "dtype": "<f4", "data_file": "sequences.bin",
             "data_bytes": len(bin_), "fps": 30.0, "body": "neutral",
             "split": {"train": [split_name or "a.npz"], "validation": [], "test": []}, "sequences": [rec]}
    return json.dumps(index).encode(), bytes(bin_)


def pair(first, second):
    """The two-part inputs of fuzz_dataset / fuzz_viewer_motion: 4-byte length of the first part."""
    return struct.pack("<I", len(first)) + first + second


def main():
    # Only the seeds below are (re)written; files libFuzzer added (grown corpora, crash regressions) stay.
    # ---- safetensors, tracker model, CLIP: our files and the handcrafted bad ones ----
    bad = os.path.join(ROOT, "tests", "data", "bad_weights")
    for f in sorted(os.listdir(bad)):
        if f.endswith(".safetensors"):
            copy("safetensors", os.path.join("tests", "data", "bad_weights", f))
    copy("safetensors", "data/clip_example.safetensors")
    copy("tracker_model", "data/models/tiny_tracker.safetensors")
    for f in ("good.safetensors", "nan_value.safetensors", "header_not_json.safetensors"):
        copy("tracker_model", os.path.join("tests", "data", "bad_weights", f))
    copy("clip", "data/clip_example.safetensors")
    copy("clip", "tests/data/bad_weights/good.safetensors")
    # ---- npy / npz ----
    for d in ("bad_npz", "npy"):
        for f in sorted(os.listdir(os.path.join(ROOT, "tests", "data", d))):
            src = os.path.join("tests", "data", d, f)
            if f.endswith(".npy"):
                copy("npy", src)
            elif f.endswith(".npz"):
                copy("npz", src)
    put("npz", "amass_smplh_3.npz", amass_file())
    # ---- AMASS / MoSh ----
    put("amass", "smplh_3frames.npz", amass_file())
    put("amass", "smpl_2frames.npz", amass_file(n=2, width=72, fps=59.99999))
    put("amass", "mosh_pack.npz", mosh_pack())
    put("amass", "bad_fps_1e-9.npz", amass_file(fps=1e-9))
    put("amass", "bad_rotation_1e300.npz", amass_file(pose_values=[1e300] + poses(3, 156)[1:]))
    put("amass", "bad_gender.npz", amass_file(gender="robot"))
    put("amass", "smplx_width.npz", amass_file(width=165))
    # ---- BVH ----
    for f in sorted(os.listdir(os.path.join(ROOT, "tests", "data", "bvh_bad"))):
        if f.endswith(".bvh"):
            copy("bvh", os.path.join("tests", "data", "bvh_bad", f))
    deep = "HIERARCHY\n" + "".join("%s j%d\n{\nOFFSET 0 1 0\nCHANNELS 1 Zrotation\n" % ("ROOT" if i == 0 else "JOINT", i)
                                   for i in range(1100)) + "}\n" * 1100 + "MOTION\nFrames: 1\nFrame Time: 0.03\n" + "0 " * 1100 + "\n"
    put("bvh", "nested_1100.bvh", deep)
    put("bvh", "non_utf8_name.bvh", open(os.path.join(ROOT, "tests/data/bvh_bad/good.bvh"), "rb").read().replace(b"ROOT hips", b"ROOT hi\xffps", 1))
    # ---- device CSV ----
    for f in ("bad_column.csv", "bad_number.csv"):
        copy("device_csv", os.path.join("tests", "data", "track", f))
    put("device_csv", "good.csv", csv([0.0, 0.0333, 0.0667, 0.1]))
    put("device_csv", "unix_seconds.csv", csv([1734567890.0, 1734567890.0333]))
    put("device_csv", "time_1e20.csv", csv([1e20, 2e20]))
    put("device_csv", "time_nanoseconds.csv", csv([1734567890123456789, 1734567890156789012]))
    put("device_csv", "time_1e16_plus_4i.csv", csv([10000000000000000 + 4 * i for i in range(4)]))
    put("device_csv", "nul_in_value.csv", csv([0.0]).replace("\n0.0,", "\n0.0\0,"))
    put("device_csv", "crlf_comments.csv", "# a comment\r\n" + csv([0.0, 0.5]).replace("\n", "\r\n"))
    # ---- config ----
    for f in sorted(os.listdir(os.path.join(ROOT, "configs"))):
        copy("config", os.path.join("configs", f))
    tiny = json.load(open(os.path.join(ROOT, "configs", "tiny.json")))
    for key, val in (("d_model", 1000000000), ("feedforward", 2000000000), ("layers", 1000000)):
        j = json.loads(json.dumps(tiny))
        j["model"]["prior"][key] = val
        put("config", "too_large_%s.json" % key, json.dumps(j))
    j = json.loads(json.dumps(tiny))
    j["window"] = 100000
    put("config", "too_large_window.json", json.dumps(j))
    put("config", "duplicate_key.json", json.dumps(tiny).replace('"window": 12', '"window": 12, "window": 13', 1))
    put("config", "deep.json", "[" * 200 + "]" * 200)
    # ---- split ----
    for f in sorted(os.listdir(os.path.join(ROOT, "data", "splits"))):
        if f.endswith(".json"):
            copy("split", os.path.join("data", "splits", f))
    put("split", "small.json", json.dumps({"about": "x", "train": ["a.npz"], "validation": ["b.npz"], "test": ["pack.npz:x"]}))
    put("split", "duplicate_list.json", '{"train": ["a.npz"], "validation": [], "test": [], "train": ["b.npz"]}')
    put("split", "name_twice.json", json.dumps({"train": ["a.npz"], "validation": ["a.npz"], "test": []}))
    # ---- prepared dataset (fuzz_dataset input: 4-byte length, dataset.json, sequences.bin) ----
    put("dataset", "good.bin", pair(*dataset()))
    put("dataset", "nan.bin", pair(*dataset(nan=True)))
    put("dataset", "split_names_nothing.bin", pair(*dataset(split_name="nothing.npz")))
    j, b = dataset()
    put("dataset", "duplicate_key.bin", pair(j.replace(b'"fps": 30.0', b'"fps": 30.0, "fps": 60.0', 1), b))
    put("dataset", "truncated_bin.bin", pair(j, b[:100]))
    # ---- checkpoint manifest and log ----
    manifest = {"format": "sparsepose-checkpoint", "version": 1, "stage": "prior", "epoch": 0, "batch": 4, "step": 4,
                "done": False, "rng": {"store": {"words": [1, 2, 3, 4], "has_spare": False, "spare_bits": 0},
                                       "augment": {"words": [5, 6, 7, 8], "has_spare": True, "spare_bits": 4607182418800017408}},
                "log_bytes": 1000, "threads": 2, "elapsed_seconds": 1.5, "model_file": "checkpoint-000000004.model.safetensors",
                "optim_file": "checkpoint-000000004.optim.safetensors"}
    text = json.dumps(manifest, sort_keys=True, separators=(",", ":"))
    manifest["checksum"] = zlib.crc32(text.encode()) & 0xFFFFFFFF
    put("checkpoint", "good.json", json.dumps(manifest, indent=1))
    edited = dict(manifest, step=2)
    put("checkpoint", "edited_step.json", json.dumps(edited, indent=1))
    put("checkpoint", "no_checksum.json", json.dumps({k: v for k, v in manifest.items() if k != "checksum"}))
    put("checkpoint", "bad_file_name.json", json.dumps(dict(manifest, model_file="../x")))
    put("log", "good.jsonl", '{"kind": "train", "epoch": 0, "step": 1, "batch": 0, "windows": 8, "lr": 0.001, '
        '"loss": {"total": 1.5, "rot": 1.0}, "seconds": 0.1}\n\n{"kind": "validation", "epoch": 0, "step": 1, '
        '"windows": 4, "loss": {"total": 1.2}, "seconds": 0.2}\n')
    put("log", "bad_line.jsonl", '{"kind": "train"}\n{"kind": \n')
    # ---- viewer motion (fuzz_viewer_motion input: 4-byte length, index.json, predictions .npz) ----
    pred = open(os.path.join(ROOT, "tests", "data", "viewer", "predictions.npz"), "rb").read()
    put("viewer_motion", "no_index.bin", pair(b"", pred))
    put("viewer_motion", "index_fps_60.bin", pair(json.dumps({"sequences": [{"file": "pred.npz", "fps": 60}]}).encode(), pred))
    put("viewer_motion", "index_fps_minus_5.bin", pair(json.dumps({"sequences": [{"file": "pred.npz", "fps": -5}]}).encode(), pred))
    put("viewer_motion", "small_pred.bin", pair(b"", npz([("pred_joints", npy("<f4", (2, 22, 3), [0.1] * 132))])))
    # ---- pose streams (the viewer's .jsonl input, `track --out X.jsonl`) ----
    names = ["pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2", "left_ankle",
             "right_ankle", "spine3", "left_foot", "right_foot", "neck", "left_collar", "right_collar", "head",
             "left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist"]
    parents = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19]

    def stream(frame, times, pos=None):
        h = {"format": "sparsepose-pose-stream", "version": 1, "joints": names, "parents": parents, "frame": frame,
             "units": "m", "quaternion": "xyzw"}
        lines = [json.dumps(h, separators=(",", ":"))]
        for i, t in enumerate(times):
            p = pos if pos is not None else [[0.01 * j, 1.0 + 0.02 * j + 0.001 * i, 0.0] for j in range(22)]
            lines.append(json.dumps({"t": t, "root": p[0], "rot": [[0, 0, 0, 1]] * 22, "pos": p}, separators=(",", ":")))
        return "\n".join(lines) + "\n"
    for frame in ("y_up", "internal", "amass", "openxr", "unity"):
        put("pose_stream", "good_%s.jsonl" % frame, stream(frame, [0.0, 1 / 30, 2 / 30]))
    put("pose_stream", "header_only.jsonl", stream("unity", []))
    put("pose_stream", "repeated_time.jsonl", stream("openxr", [0.0, 0.0]))
    put("pose_stream", "unknown_frame.jsonl", stream("z_down", [0.0]))
    put("pose_stream", "rate_1e6.jsonl", stream("amass", [0.0, 1e-6, 2e-6]))
    put("pose_stream", "short_pos.jsonl", stream("y_up", [0.0]).replace('"pos":[[0.0,1.0,0.0],', '"pos":[[0.0,1.0],', 1))
    put("pose_stream", "huge_values.jsonl", stream("openxr", [0.0, 0.1], [[1e308, -1e308, 1e308]] * 22))
    put("pose_stream", "crlf.jsonl", stream("unity", [0.0, 0.5]).replace("\n", "\r\n"))


if __name__ == "__main__":
    main()
