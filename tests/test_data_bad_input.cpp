// Bad input to the data readers (data/amass.hpp, data/prepare.hpp, data/dataset.hpp): the kinds of defect
// the bad-input probe of issue 13 found, each refused where the data enter with a message naming the file
// and the field. The inputs are the bundled real AMASS clips (data/README.md) with one field edited.
#include <doctest/doctest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <sparsepose/data/amass.hpp>
#include <sparsepose/data/dataset.hpp>
#include <sparsepose/data/prepare.hpp>
#include <sparsepose/io/npz.hpp>
#include <string>
#include <vector>

#include "test_util.hpp"

namespace test_data_bad_input {
using namespace sparsepose_test;

namespace fs = std::filesystem;
using sparsepose::io::NpyArray;

const std::string kClip = SPARSEPOSE_SOURCE_DIR "/data/amass_smplh/sup__clap_sync_poses__16594dd0.npz";
const std::string kClip2 = SPARSEPOSE_SOURCE_DIR "/data/amass_smplh/sup__clap_sync_poses__ef6bdee3.npz";


inline std::string tmp_dir(const std::string& name) { return fresh_temp_dir("test_data_bad_input", name); }

// `kClip` rewritten to `out` with `edit` applied to its arrays.
template <class Edit>
std::string edited_clip(const std::string& out, Edit&& edit) {
    std::map<std::string, NpyArray> arrays = sparsepose::io::read_npz(kClip);
    edit(arrays);
    std::vector<std::pair<std::string, NpyArray>> list(arrays.begin(), arrays.end());
    fs::create_directories(fs::path(out).parent_path());
    sparsepose::io::write_npz(out, list);
    return out;
}
inline void set_f8(NpyArray& a, size_t i, double v) {
    REQUIRE(a.dtype == "<f8");
    std::memcpy(a.bytes.data() + 8 * i, &v, 8);
}

inline void write_split(const std::string& path, const std::vector<std::string>& train) {
    std::ofstream(path) << nlohmann::json{{"train", train}, {"validation", nlohmann::json::array()}, {"test", nlohmann::json::array()}};
}

}  // namespace test_data_bad_input

TEST_CASE("bad input: an AMASS mocap_framerate of 1e-9 is refused naming the file and field (no bad_alloc)") {
    using namespace test_data_bad_input;
    const std::string dir = tmp_dir("fps");
    for (double fps : {1e-9, 1e6, -1.0, std::nan("")}) {
        const std::string p = edited_clip(dir + "/c.npz", [&](auto& a) { set_f8(a.at("mocap_framerate"), 0, fps); });
        const std::string e = error_of([&] { sparsepose::data::load_amass(p); });
        CHECK_MESSAGE(has(e, "amass " + p + ": field 'mocap_framerate' is "), fps);
        CHECK_MESSAGE(has(e, "expected a frame rate in [1, 1000] fps"), fps);
    }
}

TEST_CASE("bad input: a 1e300 rotation in an AMASS file is reported with the file name, frame and column") {
    using namespace test_data_bad_input;
    const std::string dir = tmp_dir("rot");
    const std::string p = edited_clip(dir + "/c.npz", [&](auto& a) { set_f8(a.at("poses"), 156 * 2 + 4, 1e300); });
    CHECK(has(error_of([&] { sparsepose::data::load_amass(p); }), "amass " + p + ": field 'poses' frame 2 column 4 is 1e+300"));
    const std::string q = edited_clip(dir + "/t.npz", [&](auto& a) { set_f8(a.at("trans"), 3 + 2, 1e9); });
    CHECK(has(error_of([&] { sparsepose::data::load_amass(q); }), "amass " + q + ": field 'trans' frame 1 axis 2 is 1e+09"));
}

TEST_CASE("bad input: prepare --fps 1e6 is refused before anything is allocated or written") {
    using namespace test_data_bad_input;
    const std::string dir = tmp_dir("prepare_fps");
    write_split(dir + "/split.json", {"c.npz"});
    fs::copy_file(kClip, dir + "/c.npz");
    sparsepose::data::PrepareOptions opt;
    opt.fps = 1e6;
    const std::string e = error_of([&] { sparsepose::data::prepare_dataset({dir + "/c.npz"}, dir + "/split.json", dir + "/out", opt); });
    CHECK(has(e, "prepare: --fps 1e+06 is outside [1, 1000] fps"));
    CHECK_FALSE(fs::exists(dir + "/out"));
}

TEST_CASE("bad input: a non-UTF-8 file name under a prepare input folder is our message (not json type_error 316)") {
    using namespace test_data_bad_input;
    const std::string dir = tmp_dir("prepare_utf8");
    fs::create_directories(dir + "/in");
    fs::copy_file(kClip, dir + "/in/clap\xff.npz");
    write_split(dir + "/split.json", {"in/clap.npz"});
    sparsepose::data::PrepareOptions opt;
    opt.root = dir;
    const std::string e = error_of([&] { sparsepose::data::prepare_dataset({dir + "/in"}, dir + "/split.json", dir + "/out", opt); });
    CHECK(has(e, "prepare: the file name 'in/clap\\xff.npz'"));
    CHECK(has(e, "is not valid UTF-8"));
}

TEST_CASE("bad input: prepare failing late removes the output folder it created") {
    using namespace test_data_bad_input;
    const std::string dir = tmp_dir("prepare_late");
    fs::copy_file(kClip, dir + "/a.npz");  // good: written first
    edited_clip(dir + "/b.npz", [&](auto& a) { set_f8(a.at("poses"), 7, 1e300); });  // bad: fails after a.npz
    write_split(dir + "/split.json", {"a.npz", "b.npz"});
    sparsepose::data::PrepareOptions opt;
    const std::string out = dir + "/new/out";
    CHECK(has(error_of([&] { sparsepose::data::prepare_dataset({dir + "/a.npz", dir + "/b.npz"}, dir + "/split.json", out, opt); }),
              "b.npz: field 'poses' frame 0 column 7"));
    CHECK_FALSE(fs::exists(out));
    CHECK_FALSE(fs::exists(dir + "/new"));  // created for `out`: removed too
    // An output folder that existed before is kept (only what the writer made is removed).
    fs::create_directories(dir + "/kept");
    error_of([&] { sparsepose::data::prepare_dataset({dir + "/a.npz", dir + "/b.npz"}, dir + "/split.json", dir + "/kept", opt); });
    CHECK(fs::is_directory(dir + "/kept"));
    CHECK(fs::is_empty(dir + "/kept"));
}

namespace test_data_bad_input {
// A prepared dataset of the two clips in dir/prepared.
inline std::string prepared(const std::string& dir) {
    fs::copy_file(kClip, dir + "/a.npz");
    fs::copy_file(kClip2, dir + "/b.npz");
    std::ofstream(dir + "/split.json") << R"({"train": ["a.npz"], "validation": ["b.npz"], "test": []})";
    sparsepose::data::PrepareOptions opt;
    sparsepose::data::prepare_dataset({dir + "/a.npz", dir + "/b.npz"}, dir + "/split.json", dir + "/prepared", opt);
    return dir + "/prepared";
}
inline nlohmann::json read_index(const std::string& ds) {
    std::ifstream in(ds + "/dataset.json");
    return nlohmann::json::parse(in);
}
inline void write_index(const std::string& ds, const nlohmann::json& j) { std::ofstream(ds + "/dataset.json") << j.dump(1); }
}  // namespace test_data_bad_input

TEST_CASE("bad input: a NaN inside a prepared dataset is caught where it enters, naming the file") {
    using namespace test_data_bad_input;
    const std::string ds = prepared(tmp_dir("dataset_nan"));
    nlohmann::json index = read_index(ds);
    nlohmann::json& seq = index["sequences"][0];
    const uint64_t off = seq["arrays"]["rot6d"]["offset"].get<uint64_t>() + 4 * (132 * 3 + 5);  // frame 3
    {
        std::fstream f(ds + "/sequences.bin", std::ios::binary | std::ios::in | std::ios::out);
        const float nan = std::numeric_limits<float>::quiet_NaN();
        f.seekp(static_cast<std::streamoff>(off));
        f.write(reinterpret_cast<const char*>(&nan), 4);
    }
    // Re-seal the CRC, as a writer that had the NaN in memory would have.
    uint64_t first = UINT64_MAX, last = 0;
    for (const auto& a : seq["arrays"]) {
        uint64_t n = 4;
        for (const auto& d : a["shape"]) n *= d.get<uint64_t>();
        first = std::min(first, a["offset"].get<uint64_t>());
        last = std::max(last, a["offset"].get<uint64_t>() + n);
    }
    std::ifstream in(ds + "/sequences.bin", std::ios::binary);
    std::vector<unsigned char> bytes(last - first);
    in.seekg(static_cast<std::streamoff>(first));
    in.read(reinterpret_cast<char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
    seq["crc32"] = sparsepose::io::detail::crc32(bytes.data(), bytes.size());
    write_index(ds, index);
    const sparsepose::data::Dataset d = sparsepose::data::Dataset::open(ds);
    const std::string e = error_of([&] { d.load(0); });
    CHECK(has(e, "dataset " + ds + ": sequence 'a.npz' array 'rot6d' frame 3 holds nan"));
    CHECK(has(e, "sequences.bin must hold finite values"));
}

TEST_CASE("bad input: a dataset.json whose split names no existing sequence, or with a duplicate key") {
    using namespace test_data_bad_input;
    const std::string ds = prepared(tmp_dir("dataset_split"));
    const nlohmann::json good = read_index(ds);
    nlohmann::json j = good;
    j["split"]["train"] = {"nothing.npz"};
    write_index(ds, j);
    CHECK(has(error_of([&] { sparsepose::data::Dataset::open(ds); }), "split.train names 'nothing.npz', which is not a sequence"));
    j = good;
    j["split"]["train"] = nlohmann::json::array();
    j["split"]["test"] = {"a.npz"};
    write_index(ds, j);
    CHECK(has(error_of([&] { sparsepose::data::Dataset::open(ds); }), "split.test names 'a.npz', whose record says split 'train'"));
    std::string text = good.dump(1);
    text.insert(1, "\"fps\": 60,");
    std::ofstream(ds + "/dataset.json") << text;
    CHECK(has(error_of([&] { sparsepose::data::Dataset::open(ds); }), "duplicate key 'fps'"));
    write_index(ds, good);
    CHECK(sparsepose::data::Dataset::open(ds).size() == 2);
    // A dataset path that is a file.
    CHECK(has(error_of([&] { sparsepose::data::Dataset::open(ds + "/sequences.bin"); }), "is a file, expected a prepared dataset directory"));
}
