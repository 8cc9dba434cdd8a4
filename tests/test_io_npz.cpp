// io/npz.hpp: stored zips as np.savez writes them (plain and with zip64 records), the writer, a real
// AMASS archive, and one test per malformed-archive error. The handcrafted archives come from
// tests/data/make_io_files.py (Python's zipfile validates the good ones: `zipfile.ZipFile(f).testzip()`).
#include <doctest/doctest.h>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sparsepose/io/npz.hpp>
#include <string>
#include "test_util.hpp"

namespace test_io_npz {
using namespace sparsepose_test;

using namespace sparsepose;
using namespace sparsepose::io;

namespace {
std::string data_dir() { return test_data_dir().string(); }
std::string good(const std::string& name) { return data_dir() + "/npy/" + name; }
std::string bad(const std::string& name) { return data_dir() + "/bad_npz/" + name; }
// The message of the Error thrown by opening `path` and reading every array.
std::string error_of_load(const std::string& path) {
    try {
        read_npz(path);
    } catch (const Error& e) {
        return e.what();
    }
    return "";
}
bool has(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }
void check_two_arrays(const std::string& path) {
    NpzFile f(path);
    CHECK(f.names() == std::vector<std::string>{"a", "gender"});
    CHECK(f.contains("a"));
    CHECK(f.contains("a.npy"));
    CHECK_FALSE(f.contains("b"));
    CHECK(f.read("a").to_double() == std::vector<double>{1.0, 2.0});
    CHECK(f.read("gender").to_strings() == std::vector<std::string>{"male"});
}
}  // namespace

TEST_CASE("npz: stored archive, zip64 records, numpy's force_zip64 local headers, empty archive") {
    check_two_arrays(good("stored.npz"));
    check_two_arrays(good("zip64.npz"));
    check_two_arrays(good("numpy_style_force_zip64.npz"));
    CHECK(NpzFile(good("empty.npz")).names().empty());
}

TEST_CASE("npz: writer round trip") {
    const double d[4] = {0.25, -1.0, 2.0, 8.0};
    const float f[2] = {1.5f, -3.25f};
    NpyArray s;
    s.dtype = "|S6";
    s.shape = {};
    s.bytes = {'f', 'e', 'm', 'a', 'l', 'e'};
    const std::string path = (std::filesystem::temp_directory_path() / "sparsepose_test_npz_roundtrip.npz").string();
    write_npz(path, {{"poses", make_npy({2, 2}, d)}, {"trans", make_npy({2}, f)}, {"gender", s}});
    auto all = read_npz(path);
    REQUIRE(all.size() == 3);
    CHECK(all["poses"].shape == std::vector<int64_t>{2, 2});
    CHECK(all["poses"].to_double() == std::vector<double>{0.25, -1.0, 2.0, 8.0});
    CHECK(all["trans"].dtype == "<f4");
    CHECK(all["gender"].to_strings() == std::vector<std::string>{"female"});
    std::remove(path.c_str());
}

TEST_CASE("npz: a real AMASS archive (bundled data)") {
    // skel__CMU_01_01.npz: trans (2751, 3), gender <U4 'male', mocap_framerate 120, betas (16,),
    // dmpls (2751, 8), poses (2751, 156) (shapes of the AMASS download).
    const std::string path = SPARSEPOSE_SOURCE_DIR "/data/amass_smplh/skel__CMU_01_01.npz";
    std::ifstream probe(path);
    if (!probe) {
        MESSAGE("bundled data not present, skipped");
        return;
    }
    NpzFile f(path);
    CHECK(f.names() == std::vector<std::string>{"trans", "gender", "mocap_framerate", "betas", "dmpls", "poses"});
    CHECK(f.read("poses").shape == std::vector<int64_t>{2751, 156});
    CHECK(f.read("gender").to_strings() == std::vector<std::string>{"male"});
    CHECK(f.read("mocap_framerate").to_double()[0] == 120.0);
    // Same numbers as the numpy-written copy of its betas.
    CHECK(f.read("betas").to_double() == read_npy(good("numpy_cmu_01_01_betas.npy")).to_double());
}

TEST_CASE("npz errors: missing file") { CHECK(has(error_of_load(bad("no_such.npz")), "cannot open")); }
TEST_CASE("npz errors: not a zip") {
    auto e = error_of_load(bad("npz_not_a_zip.npz"));
    CHECK(has(e, "npz_not_a_zip.npz"));
    CHECK(has(e, "not a zip archive"));
}
TEST_CASE("npz errors: a .npy file given as .npz") {
    CHECK(has(error_of_load(bad("npz_is_npy.npz")), "this is a .npy file, not an .npz archive"));
}
TEST_CASE("npz errors: truncated archive") {
    CHECK(has(error_of_load(bad("npz_truncated.npz")), "no end-of-central-directory record"));
}
TEST_CASE("npz errors: deflate-compressed entry says how to convert") {
    auto e = error_of_load(bad("npz_deflate.npz"));
    CHECK(has(e, "entry 'a.npy' is deflate-compressed (np.savez_compressed)"));
    CHECK(has(e, "np.savez('OUT.npz', **d)"));
}
TEST_CASE("npz errors: other compression method") {
    CHECK(has(error_of_load(bad("npz_bzip2.npz")), "compression method 12"));
}
TEST_CASE("npz errors: CRC mismatch") {
    CHECK(has(error_of_load(bad("npz_crc_mismatch.npz")), "entry 'a.npy': CRC-32 mismatch"));
}
TEST_CASE("npz errors: bad .npy inside names archive and entry") {
    auto e = error_of_load(bad("npz_bad_npy_entry.npz"));
    CHECK(has(e, "npz_bad_npy_entry.npz:a.npy"));
    CHECK(has(e, "data size mismatch"));
}
TEST_CASE("npz errors: duplicate entry") {
    CHECK(has(error_of_load(bad("npz_duplicate_entry.npz")), "duplicate entry 'a.npy'"));
}
TEST_CASE("npz errors: encrypted entry") {
    CHECK(has(error_of_load(bad("npz_encrypted.npz")), "entry 'a.npy' is encrypted"));
}
TEST_CASE("npz errors: central directory out of range") {
    CHECK(has(error_of_load(bad("npz_cd_out_of_range.npz")), "does not fit before the end record"));
}
TEST_CASE("npz errors: entry count larger than the directory") {
    CHECK(has(error_of_load(bad("npz_entry_count_lies.npz")), "claims 5000 entries"));
}
TEST_CASE("npz errors: entry data past its end") {
    CHECK(has(error_of_load(bad("npz_data_past_end.npz")), "runs into the central directory"));
}
TEST_CASE("npz errors: bad local header") {
    CHECK(has(error_of_load(bad("npz_bad_local_header.npz")), "bad local header signature"));
}
TEST_CASE("npz errors: multi-disk archive") {
    CHECK(has(error_of_load(bad("npz_multi_disk.npz")), "multi-disk"));
}
TEST_CASE("npz errors: asking for an absent array lists what is there") {
    NpzFile f(good("stored.npz"));
    CHECK_THROWS_WITH_AS(f.read("poses"), doctest::Contains("no array 'poses' (the archive has: a, gender)"), Error);
}
}  // namespace test_io_npz
