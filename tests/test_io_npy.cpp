// io/npy.hpp: reading every .npy variant the project meets, writing float64/float32, and one test per
// malformed-file error. Expected values: the handcrafted files are written by tests/data/make_io_files.py
// (values stated there); numpy_cmu_01_01_betas.npy is a numpy-written file (the FK ground truth, tests/data/README.md) whose
// values were printed with Python's struct module.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <sparsepose/io/npy.hpp>
#include <string>
#include "test_util.hpp"

namespace test_io_npy {
using namespace sparsepose_test;

using namespace sparsepose;
using namespace sparsepose::io;

namespace {
std::string data_dir() { return test_data_dir().string(); }
std::string good(const std::string& name) { return data_dir() + "/npy/" + name; }
std::string bad(const std::string& name) { return data_dir() + "/bad_npz/" + name; }
std::string error_of_read(const std::string& path) {
    try {
        read_npy(path);
    } catch (const Error& e) {
        return e.what();
    }
    return "";
}
std::string tmp_path(const std::string& name) {
    return (std::filesystem::temp_directory_path() / ("sparsepose_test_io_npy_" + name)).string();
}
}  // namespace

TEST_CASE("npy: a numpy-written float64 file") {
    NpyArray a = read_npy(good("numpy_cmu_01_01_betas.npy"));
    CHECK(a.dtype == "<f8");
    REQUIRE(a.shape == std::vector<int64_t>{16});
    auto v = a.to_double();
    CHECK(v[0] == -0.26276120134648573);
    CHECK(v[15] == 0.5763082578968951);
}

TEST_CASE("npy: v1/v2/v3 headers, float32, int32, int64, bool, empty") {
    auto a = read_npy(good("v1_f8_2x3.npy"));
    CHECK(a.shape == std::vector<int64_t>{2, 3});
    auto v = a.to_double();
    CHECK(v == std::vector<double>{0.5, -1.25, 3.0, 1e-300, -0.0, std::ldexp(1.0, 60)});
    CHECK(std::signbit(v[4]));

    auto f = read_npy(good("v2_f4_3.npy"));
    CHECK(f.dtype == "<f4");
    CHECK(f.to_double() == std::vector<double>{1.5, -2.0, static_cast<double>(0.1f)});

    auto i = read_npy(good("v3_i4_2x2.npy"));
    CHECK(i.to_int64() == std::vector<int64_t>{1, -2, 2147483647, -2147483647 - 1});
    CHECK(i.to_double()[3] == -2147483648.0);

    auto l = read_npy(good("i8_3.npy"));
    CHECK(l.to_int64() == std::vector<int64_t>{0, -9007199254740993LL, 9223372036854775807LL});

    auto b = read_npy(good("u1_b1.npy"));
    CHECK(b.dtype == "|b1");
    CHECK(b.to_double() == std::vector<double>{1, 0, 0, 1});

    auto e = read_npy(good("empty_0x3.npy"));
    CHECK(e.numel() == 0);
    CHECK(e.to_double().empty());

    auto p2 = read_npy(good("py2_long_shape.npy"));
    CHECK(p2.shape == std::vector<int64_t>{2, 1});
    auto fo = read_npy(good("fortran_1d.npy"));  // Fortran order of a 1-d array is the same layout
    CHECK(fo.to_double() == std::vector<double>{1.0, 2.0});
}

TEST_CASE("npy: the fast float decoding equals the byte-by-byte reference") {
    for (const char* name : {"v1_f8_2x3.npy", "v2_f4_3.npy", "numpy_cmu_01_01_betas.npy", "scalar_f8.npy", "empty_0x3.npy"}) {
        CAPTURE(name);
        auto a = read_npy(good(name));
        auto fast = a.to_double(), ref = npy_to_double_ref(a);
        REQUIRE(fast.size() == ref.size());
        CHECK((fast.empty() || std::memcmp(fast.data(), ref.data(), 8 * fast.size()) == 0));
    }
}

TEST_CASE("npy: 0-d arrays and strings") {
    auto fps = read_npy(good("scalar_f8.npy"));
    CHECK(fps.shape.empty());
    CHECK(fps.numel() == 1);
    CHECK(fps.to_double()[0] == 120.00004577636719);

    CHECK(read_npy(good("scalar_U6.npy")).to_strings() == std::vector<std::string>{"female"});
    CHECK(read_npy(good("scalar_S6.npy")).to_strings() == std::vector<std::string>{"male"});
    auto u = read_npy(good("U7_3.npy"));
    CHECK(u.itemsize() == 28);
    CHECK(u.to_strings() == std::vector<std::string>{"neutral", "caf\xc3\xa9", "\xf0\x9f\x98\x80"});
    CHECK(read_npy(good("S5_2.npy")).to_strings() == std::vector<std::string>{"ab", "hello"});
    // Wrong-kind conversions are errors, not garbage.
    CHECK_THROWS_WITH_AS(u.to_double(), doctest::Contains("numeric"), Error);
    CHECK_THROWS_WITH_AS(fps.to_strings(), doctest::Contains("<U or |S"), Error);
    CHECK_THROWS_WITH_AS(fps.to_int64(), doctest::Contains("integer"), Error);
}

TEST_CASE("npy: write float64 and float32, read back bit-exact, numpy-compatible header") {
    const double d[6] = {1.0, -2.5, 1e-310, 3.141592653589793, -0.0, 1e300};
    const std::string p = tmp_path("f8.npy");
    write_npy(p, {2, 3}, d);
    auto raw = read_file_bytes(p);
    CHECK((raw.size() - 6 * 8) % 64 == 0);  // data aligned to 64 bytes as numpy does
    CHECK(std::string(raw.begin() + 10, raw.begin() + 80).find("{'descr': '<f8', 'fortran_order': False, 'shape': (2, 3), }") == 0);
    auto a = read_npy(p);
    CHECK(a.shape == std::vector<int64_t>{2, 3});
    auto v = a.to_double();
    for (int i = 0; i < 6; ++i) CHECK(std::memcmp(&v[i], &d[i], 8) == 0);

    const float f[3] = {0.1f, -7.0f, 3e38f};
    const std::string q = tmp_path("f4.npy");
    write_npy(q, {3}, f);
    auto b = read_npy(q);
    CHECK(b.dtype == "<f4");
    CHECK(b.shape == std::vector<int64_t>{3});
    CHECK(b.to_double() == std::vector<double>{0.1f, -7.0f, 3e38f});

    const double s = 42.0;  // 0-d
    write_npy(p, {}, &s);
    auto c = read_npy(p);
    CHECK(c.shape.empty());
    CHECK(c.to_double() == std::vector<double>{42.0});
    std::remove(p.c_str());
    std::remove(q.c_str());
    CHECK_THROWS_WITH_AS(write_npy(tmp_path("no/such/dir/x.npy"), {1}, d), doctest::Contains("cannot write"), Error);
}

TEST_CASE("npy errors: missing file") {
    CHECK(error_of_read(bad("no_such_file.npy")).find("cannot open") != std::string::npos);
}
TEST_CASE("npy errors: truncated data") {
    auto e = error_of_read(bad("npy_truncated_data.npy"));
    CHECK(e.find("npy_truncated_data.npy") != std::string::npos);
    CHECK(e.find("data size mismatch: shape [2, 3] of dtype '<f8' needs 48 bytes, the file has 40") != std::string::npos);
}
TEST_CASE("npy errors: extra data") {
    CHECK(error_of_read(bad("npy_extra_data.npy")).find("needs 16 bytes, the file has 24") != std::string::npos);
}
TEST_CASE("npy errors: wrong magic") {
    CHECK(error_of_read(bad("npy_wrong_magic.npy")).find("wrong magic") != std::string::npos);
}
TEST_CASE("npy errors: file shorter than the fixed preamble") {
    CHECK(error_of_read(bad("npy_too_short.npy")).find("truncated (7 bytes") != std::string::npos);
}
TEST_CASE("npy errors: unknown format version") {
    CHECK(error_of_read(bad("npy_bad_version.npy")).find("unsupported format version 4.0") != std::string::npos);
}
TEST_CASE("npy errors: header cut off") {
    CHECK(error_of_read(bad("npy_header_truncated.npy")).find("truncated header") != std::string::npos);
}
TEST_CASE("npy errors: malformed header dict") {
    CHECK(error_of_read(bad("npy_header_malformed.npy")).find("malformed header") != std::string::npos);
}
TEST_CASE("npy errors: header without shape") {
    CHECK(error_of_read(bad("npy_header_missing_shape.npy")).find("lacks 'shape'") != std::string::npos);
}
TEST_CASE("npy errors: Fortran order") {
    auto e = error_of_read(bad("npy_fortran_order.npy"));
    CHECK(e.find("Fortran-order arrays are not supported (shape [2, 3])") != std::string::npos);
}
TEST_CASE("npy errors: big-endian") {
    CHECK(error_of_read(bad("npy_big_endian.npy")).find("big-endian dtype '>f8'") != std::string::npos);
}
TEST_CASE("npy errors: object dtype") {
    CHECK(error_of_read(bad("npy_object_dtype.npy")).find("unsupported dtype '|O'") != std::string::npos);
}
TEST_CASE("npy errors: complex dtype") {
    CHECK(error_of_read(bad("npy_complex_dtype.npy")).find("unsupported dtype '<c16'") != std::string::npos);
}
TEST_CASE("npy errors: structured dtype") {
    CHECK(error_of_read(bad("npy_structured_dtype.npy")).find("structured") != std::string::npos);
}
TEST_CASE("npy errors: shape whose size overflows") {
    CHECK(error_of_read(bad("npy_huge_shape.npy")).find("more than 2^64") != std::string::npos);
}
TEST_CASE("npy errors: negative dimension") {
    CHECK(error_of_read(bad("npy_negative_dim.npy")).find("bad dimension") != std::string::npos);
}
TEST_CASE("npy errors: deeply nested header") {
    CHECK(error_of_read(bad("npy_deep_nesting.npy")).find("nesting too deep") != std::string::npos);
}
TEST_CASE("npy errors: in-memory images name the entry, short buffers") {
    const unsigned char junk[3] = {1, 2, 3};
    CHECK_THROWS_WITH_AS(parse_npy(junk, 3, "a.npz:poses.npy"), doctest::Contains("a.npz:poses.npy"), Error);
    NpyArray inconsistent;
    inconsistent.dtype = "<f8";
    inconsistent.shape = {4};
    inconsistent.bytes.resize(8);
    CHECK_THROWS_WITH_AS(inconsistent.to_double(), doctest::Contains("needs 32 bytes"), Error);
    CHECK_THROWS_WITH_AS(encode_npy(inconsistent), doctest::Contains("needs 32 bytes"), Error);
}
}  // namespace test_io_npy
