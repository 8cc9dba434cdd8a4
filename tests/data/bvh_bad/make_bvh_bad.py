#!/usr/bin/env python3
"""Writes the malformed BVH files of tests/test_io_bvh.cpp: one defect each, named after the defect.

Deterministic, python3 standard library only; run from the repository root:
    python3 tests/data/bvh_bad/make_bvh_bad.py
Each file is `good.bvh` (also written) with one change.
"""
import os

HERE = os.path.dirname(os.path.abspath(__file__))

GOOD = """HIERARCHY
ROOT hips
{
\tOFFSET 0 0 0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\tJOINT spine
\t{
\t\tOFFSET 0 10 0
\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0 5 0
\t\t}
\t}
}
MOTION
Frames: 2
Frame Time: 0.0333333
0 90 0 0 0 0 0 0 0
1 90 0 90 0 0 0 0 0
"""


def variant(old, new, count=1):
    assert GOOD.count(old) >= count, old
    return GOOD.replace(old, new, count)


FILES = {
    "good.bvh": GOOD,
    "no_hierarchy.bvh": variant("HIERARCHY\n", ""),
    "missing_motion.bvh": GOOD[: GOOD.index("MOTION")],
    "unbalanced_missing_close.bvh": variant("\t\t}\n\t}\n}\n", "\t\t}\n\t}\n"),
    "unbalanced_extra_close.bvh": variant("\t}\n}\n", "\t}\n}\n}\n"),
    "unknown_channel.bvh": variant("CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 3 Zrotation Wrotation Yrotation"),
    "channel_count_mismatch.bvh": variant("CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 3 Zrotation Xrotation"),
    "unknown_keyword.bvh": variant("\t\tOFFSET 0 10 0\n", "\t\tOFSET 0 10 0\n"),
    "wrong_value_count.bvh": variant("1 90 0 90 0 0 0 0 0\n", "1 90 0 90 0 0 0 0\n"),
    "non_numeric_value.bvh": variant("1 90 0 90 0 0 0 0 0\n", "1 90 0 abc 0 0 0 0 0\n"),
    "nan_value.bvh": variant("1 90 0 90 0 0 0 0 0\n", "1 90 0 nan 0 0 0 0 0\n"),
    "fewer_frames.bvh": variant("Frames: 2\n", "Frames: 3\n"),
    "more_frames.bvh": variant("Frames: 2\n", "Frames: 1\n"),
    "bad_frame_time.bvh": variant("Frame Time: 0.0333333\n", "Frame Time: 0\n"),
    "missing_frames_line.bvh": variant("Frames: 2\n", ""),
}

for name, text in FILES.items():
    with open(os.path.join(HERE, name), "w", newline="\n") as f:
        f.write(text)
print("wrote", len(FILES), "files to", HERE)
