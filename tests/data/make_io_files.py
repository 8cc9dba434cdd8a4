#!/usr/bin/env python3
"""Writes the handcrafted .npy / .npz files used by tests/test_io.cpp (python3 standard library only).

    python3 tests/data/make_io_files.py      # from the repository root

tests/data/npy/      well-formed files in the variants numpy can produce (v1/v2/v3 headers, dtypes,
                     0-d arrays, Python-2 'L' shapes), with values the test checks by hand.
tests/data/bad_npz/  malformed files, one defect each, named after the defect.
The output is deterministic; the files are committed so the tests do not need Python.
"""
import io
import os
import struct
import zipfile
import zlib

ROOT = os.path.dirname(os.path.abspath(__file__))
GOOD = os.path.join(ROOT, "npy")
BAD = os.path.join(ROOT, "bad_npz")


def npy(header, data, version=(1, 0), pad=True):
    """An .npy image with the given header dict text and raw data bytes."""
    h = header
    pre = 10 if version[0] == 1 else 12
    if pad:
        total = pre + len(h) + 1
        h = h + " " * ((64 - total % 64) % 64)
    h = (h + "\n").encode("utf-8")
    lenfield = struct.pack("<H", len(h)) if version[0] == 1 else struct.pack("<I", len(h))
    return b"\x93NUMPY" + bytes(version) + lenfield + h + data


def hdr(descr, shape, fortran=False):
    shape_s = "(" + ", ".join(str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"
    return "{'descr': '%s', 'fortran_order': %s, 'shape': %s, }" % (descr, "True" if fortran else "False", shape_s)


def f8(*v):
    return struct.pack("<%dd" % len(v), *v)


def write(folder, name, data):
    with open(os.path.join(folder, name), "wb") as f:
        f.write(data)


def u32(s, n):
    """numpy <Un element: UTF-32LE, NUL padded to n code points."""
    b = s.encode("utf-32-le")
    return b + b"\0" * (4 * n - len(b))


def main():
    os.makedirs(GOOD, exist_ok=True)
    os.makedirs(BAD, exist_ok=True)
    # ---- well-formed ----
    write(GOOD, "v1_f8_2x3.npy", npy(hdr("<f8", (2, 3)), f8(0.5, -1.25, 3.0, 1e-300, -0.0, 2.0 ** 60)))
    write(GOOD, "v2_f4_3.npy", npy(hdr("<f4", (3,)), struct.pack("<3f", 1.5, -2.0, 0.1), version=(2, 0)))
    write(GOOD, "v3_i4_2x2.npy", npy(hdr("<i4", (2, 2)), struct.pack("<4i", 1, -2, 2147483647, -2147483648), version=(3, 0)))
    write(GOOD, "i8_3.npy", npy(hdr("<i8", (3,)), struct.pack("<3q", 0, -9007199254740993, 9223372036854775807)))
    write(GOOD, "u1_b1.npy", npy(hdr("|b1", (4,)), bytes([1, 0, 0, 1])))
    write(GOOD, "scalar_f8.npy", npy(hdr("<f8", ()), f8(120.00004577636719)))
    write(GOOD, "scalar_U6.npy", npy(hdr("<U6", ()), u32("female", 6)))
    write(GOOD, "scalar_S6.npy", npy(hdr("|S6", ()), b"male\0\0"))
    write(GOOD, "U7_3.npy", npy(hdr("<U7", (3,)), u32("neutral", 7) + u32("caf\u00e9", 7) + u32("\U0001F600", 7)))
    write(GOOD, "S5_2.npy", npy(hdr("|S5", (2,)), b"ab\0\0\0" + b"hello"))
    write(GOOD, "py2_long_shape.npy", npy("{'descr': '<f8', 'fortran_order': False, 'shape': (2L, 1L), }", f8(7.0, 8.0)))
    write(GOOD, "fortran_1d.npy", npy(hdr("<f8", (2,), fortran=True), f8(1.0, 2.0)))
    write(GOOD, "empty_0x3.npy", npy(hdr("<f8", (0, 3)), b""))
    # ---- malformed .npy ----
    write(BAD, "npy_truncated_data.npy", npy(hdr("<f8", (2, 3)), f8(1, 2, 3, 4, 5)))
    write(BAD, "npy_extra_data.npy", npy(hdr("<f8", (2,)), f8(1, 2, 3)))
    write(BAD, "npy_wrong_magic.npy", b"\x93NUMPX" + npy(hdr("<f8", (1,)), f8(1))[6:])
    write(BAD, "npy_too_short.npy", b"\x93NUMPY\x01")
    write(BAD, "npy_bad_version.npy", npy(hdr("<f8", (1,)), f8(1), version=(4, 0)))
    write(BAD, "npy_header_truncated.npy", npy(hdr("<f8", (1,)), b"")[:40])
    write(BAD, "npy_header_malformed.npy", npy("{'descr': '<f8', 'fortran_order': False, 'shape': (2, 3), ", f8(*range(6))))
    write(BAD, "npy_header_missing_shape.npy", npy("{'descr': '<f8', 'fortran_order': False, }", f8(1)))
    write(BAD, "npy_fortran_order.npy", npy(hdr("<f8", (2, 3), fortran=True), f8(*range(6))))
    write(BAD, "npy_big_endian.npy", npy(hdr(">f8", (2,)), struct.pack(">2d", 1, 2)))
    write(BAD, "npy_object_dtype.npy", npy(hdr("|O", (1,)), b"\0" * 8))
    write(BAD, "npy_complex_dtype.npy", npy(hdr("<c16", (1,)), b"\0" * 16))
    write(BAD, "npy_structured_dtype.npy",
          npy("{'descr': [('a', '<f8'), ('b', '<i4')], 'fortran_order': False, 'shape': (1,), }", b"\0" * 12))
    write(BAD, "npy_huge_shape.npy", npy(hdr("<f8", (4294967296, 4294967296, 16)), f8(1)))
    write(BAD, "npy_negative_dim.npy", npy("{'descr': '<f8', 'fortran_order': False, 'shape': (-1, 3), }", f8(1)))
    write(BAD, "npy_deep_nesting.npy", npy("{'descr': '<f8', 'fortran_order': False, 'shape': " + "(" * 50 + ")" * 50 + ", }", f8(1)))
    # ---- .npz ----
    a = npy(hdr("<f8", (2,)), f8(1.0, 2.0))
    b = npy(hdr("<U4", ()), u32("male", 4))
    write(GOOD, "stored.npz", stored_zip([("a.npy", a), ("gender.npy", b)]))
    write(GOOD, "zip64.npz", zip64_zip([("a.npy", a), ("gender.npy", b)]))
    write(GOOD, "numpy_style_force_zip64.npz", python_zip([("a.npy", a), ("gender.npy", b)], force_zip64=True))
    write(GOOD, "empty.npz", stored_zip([]))
    good = stored_zip([("a.npy", a), ("gender.npy", b)])
    write(BAD, "npz_not_a_zip.npz", b"this is not a zip archive, just text that is long enough\n")
    write(BAD, "npz_is_npy.npz", a)
    write(BAD, "npz_truncated.npz", good[: len(good) // 2])
    write(BAD, "npz_deflate.npz", python_zip([("a.npy", a)], compression=zipfile.ZIP_DEFLATED))
    write(BAD, "npz_bzip2.npz", python_zip([("a.npy", a)], compression=zipfile.ZIP_BZIP2))
    corrupt = bytearray(good)
    corrupt[30 + len("a.npy") + 64 + 3] ^= 0x40  # one bit of a's data
    write(BAD, "npz_crc_mismatch.npz", bytes(corrupt))
    write(BAD, "npz_bad_npy_entry.npz", stored_zip([("a.npy", a[:-3])]))
    write(BAD, "npz_duplicate_entry.npz", stored_zip([("a.npy", a), ("a.npy", a)]))
    write(BAD, "npz_encrypted.npz", stored_zip([("a.npy", a)], cd_flags=1))
    write(BAD, "npz_cd_out_of_range.npz", stored_zip([("a.npy", a)], cd_offset_delta=1000))
    write(BAD, "npz_entry_count_lies.npz", stored_zip([("a.npy", a)], count_override=5000))
    write(BAD, "npz_data_past_end.npz", stored_zip([("a.npy", a)], size_delta=40))
    write(BAD, "npz_bad_local_header.npz", stored_zip([("a.npy", a)], local_sig=b"PK\x09\x09"))
    write(BAD, "npz_multi_disk.npz", stored_zip([("a.npy", a)], disk=1))


def stored_zip(entries, cd_flags=0, cd_offset_delta=0, count_override=None, size_delta=0,
               local_sig=b"PK\x03\x04", disk=0):
    """A stored zip written field by field (so single fields can be broken)."""
    out = bytearray()
    cd = bytearray()
    for name, data in entries:
        nm = name.encode()
        crc = zlib.crc32(data) & 0xFFFFFFFF
        off = len(out)
        out += local_sig + struct.pack("<HHHHHIIIHH", 20, 0, 0, 0, 0x21, crc, len(data), len(data), len(nm), 0) + nm + data
        cd += struct.pack("<IHHHHHHIIIHHHHHII", 0x02014B50, 20, 20, cd_flags, 0, 0, 0x21, crc,
                          len(data) + size_delta, len(data) + size_delta, len(nm), 0, 0, 0, 0, 0, off) + nm
    n = len(entries) if count_override is None else count_override
    cd_off = len(out)
    out += cd
    out += struct.pack("<IHHHHIIH", 0x06054B50, disk, disk, n, n, len(cd), cd_off + cd_offset_delta, 0)
    return bytes(out)


def zip64_zip(entries):
    """A stored zip that uses the zip64 records throughout (sizes and offsets in the extra field)."""
    out = bytearray()
    cd = bytearray()
    for name, data in entries:
        nm = name.encode()
        crc = zlib.crc32(data) & 0xFFFFFFFF
        off = len(out)
        lextra = struct.pack("<HHQQ", 1, 16, len(data), len(data))
        out += b"PK\x03\x04" + struct.pack("<HHHHHIIIHH", 45, 0, 0, 0, 0x21, crc, 0xFFFFFFFF, 0xFFFFFFFF,
                                           len(nm), len(lextra)) + nm + lextra + data
        cextra = struct.pack("<HHQQQ", 1, 24, len(data), len(data), off)
        cd += struct.pack("<IHHHHHHIIIHHHHHII", 0x02014B50, 45, 45, 0, 0, 0, 0x21, crc, 0xFFFFFFFF, 0xFFFFFFFF,
                          len(nm), len(cextra), 0, 0, 0, 0, 0xFFFFFFFF) + nm + cextra
    cd_off = len(out)
    out += cd
    z64 = len(out)
    out += struct.pack("<IQHHIIQQQQ", 0x06064B50, 44, 45, 45, 0, 0, len(entries), len(entries), len(cd), cd_off)
    out += struct.pack("<IIQI", 0x07064B50, 0, z64, 1)
    out += struct.pack("<IHHHHIIH", 0x06054B50, 0, 0, 0xFFFF, 0xFFFF, 0xFFFFFFFF, 0xFFFFFFFF, 0)
    return bytes(out)


def python_zip(entries, compression=zipfile.ZIP_STORED, force_zip64=False):
    """What Python's zipfile (and so numpy's savez / savez_compressed) writes."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=compression) as z:
        for name, data in entries:
            info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = compression
            with z.open(info, "w", force_zip64=force_zip64) as f:
                f.write(data)
    return buf.getvalue()


if __name__ == "__main__":
    main()
