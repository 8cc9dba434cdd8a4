// Bad input to the readers of outside data (io/, the device CSV, the config and split JSON): each kind of
// defect the bad-input probe of issue 13 found, with its example, refused with our message naming the
// file and the field. Expected: the documented limits (docs/input_limits.md, docs/config.md), not a crash,
// a hang, std::bad_alloc or a message from inside nlohmann::json / libstdc++.
#include <doctest/doctest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sparsepose/data/split.hpp>
#include <sparsepose/io/bvh_reader.hpp>
#include <sparsepose/io/html_viewer.hpp>
#include <sparsepose/io/input_file.hpp>
#include <sparsepose/io/safetensors.hpp>
#include <sparsepose/io/viewer_motion.hpp>
#include <sparsepose/model/config.hpp>
#include <sparsepose/runtime/device_recording.hpp>
#include <sstream>
#include <string>

#include "test_util.hpp"

namespace test_io_bad_input {
using namespace sparsepose_test;

namespace fs = std::filesystem;


inline std::string tmp_dir(const std::string& name) { return fresh_temp_dir("test_io_bad_input", name); }
inline std::string write(const std::string& path, const std::string& text) {
    std::ofstream(path, std::ios::binary) << text;
    return path;
}

// A chain of `depth` joints, each with one rotation channel; one frame.
inline std::string nested_bvh(int depth) {
    std::string s = "HIERARCHY\n";
    for (int d = 0; d < depth; ++d) s += std::string(d == 0 ? "ROOT" : "JOINT") + " j" + std::to_string(d) + "\n{\nOFFSET 0 1 0\nCHANNELS 1 Zrotation\n";
    for (int d = 0; d < depth; ++d) s += "}\n";
    s += "MOTION\nFrames: 1\nFrame Time: 0.0333\n";
    for (int d = 0; d < depth; ++d) s += "0 ";
    return s + "\n";
}

// The device CSV header and one sample line at time t (all devices tracked at the origin).
inline std::string csv_header() {
    std::string h;
    for (const std::string& c : sparsepose::runtime::device_csv_columns()) h += (h.empty() ? "" : ",") + c;
    return h + "\n";
}
inline std::string csv_line(const std::string& t) {
    std::string l = t;
    for (int d = 0; d < 3; ++d) l += ",0,1.6,0,0,0,0,1,1";
    return l + "\n";
}
inline std::string csv_error(const std::string& text) {
    std::istringstream in(text);
    return error_of([&] { sparsepose::runtime::parse_device_csv(in, "rec.csv"); });
}

}  // namespace test_io_bad_input

TEST_CASE("bad input: a BVH nested 20,000 deep is an error (the parser recurses; 1,000 levels is the limit)") {
    using namespace test_io_bad_input;
    const std::string e = error_of([] { sparsepose::io::parse_bvh(nested_bvh(20000), "deep.bvh"); });
    CHECK(has(e, "bvh deep.bvh:"));
    CHECK(has(e, "nested deeper than 1000 levels"));
    // 1,000 levels still read (a real skeleton has tens).
    const sparsepose::io::BvhMotion m = sparsepose::io::parse_bvh(nested_bvh(1000), "ok.bvh");
    CHECK(m.num_joints() == 1000);
}

TEST_CASE("bad input: a BVH joint name that is not UTF-8 is our error, not json type_error 316") {
    using namespace test_io_bad_input;
    std::string text = nested_bvh(2);
    text.replace(text.find("j1"), 2, "j\xff\xfe");
    const std::string e = error_of([&] { sparsepose::io::parse_bvh(text, "names.bvh"); });
    CHECK(has(e, "bvh names.bvh:"));
    CHECK(has(e, "joint name 'j\\xff\\xfe' is not valid UTF-8"));
}

TEST_CASE("bad input: a directory where a file is expected is named as such") {
    using namespace test_io_bad_input;
    const std::string dir = tmp_dir("dir_as_file");
    CHECK(has(error_of([&] { sparsepose::io::read_bvh(dir); }), "bvh " + dir + ": is a directory, expected a file"));
    CHECK(has(error_of([&] { sparsepose::runtime::read_device_csv(dir); }), "track input " + dir + ": is a directory"));
    CHECK(has(error_of([&] { sparsepose::io::SafetensorsFile::open(dir); }), "is a directory"));
    CHECK(has(error_of([&] { sparsepose::data::read_split(dir); }), "split " + dir + ": is a directory"));
    CHECK(has(error_of([&] { sparsepose::model::read_config(dir); }), "is a directory"));
}

TEST_CASE("bad input: device CSV times too large for a double to resolve the 30 fps ticks") {
    using namespace test_io_bad_input;
    // 1e20 s and 1e300 s made `track` spin; Unix nanoseconds (1.7e18) is a realistic mistake.
    for (const char* t : {"1e20", "1e300", "1734567890123456789", "-1e11"}) {
        const std::string e = csv_error(csv_header() + csv_line(t) + csv_line("1e21"));
        CHECK_MESSAGE(has(e, "rec.csv:2: column 1 (t): time "), t);
        CHECK_MESSAGE(has(e, "nanoseconds"), t);
    }
    // 1e16 + 4 i: each sample 4 s apart after rounding (thousands of silent frames before).
    std::string text = csv_header();
    for (int i = 0; i < 5; ++i) text += csv_line(std::to_string(10000000000000000LL + 4 * i));
    CHECK(has(csv_error(text), "is beyond +-1e+10 s"));
    // Unix time in seconds is fine: a double there still resolves 0.25 microseconds.
    std::istringstream ok(csv_header() + csv_line("1734567890.0") + csv_line("1734567890.0333333"));
    const auto samples = sparsepose::runtime::parse_device_csv(ok, "unix.csv");
    REQUIRE(samples.size() == 2);
    CHECK(samples[1].t > samples[0].t);
}

TEST_CASE("bad input: NUL bytes in a device CSV value, and /dev/zero given as a CSV") {
    using namespace test_io_bad_input;
    std::string line = csv_line("0.5");
    line.insert(3, std::string("\0", 1));  // "0.5\0,..."
    CHECK(has(csv_error(csv_header() + line), "rec.csv:2: the line contains a NUL byte"));
    // Trailing garbage after a number is refused (strtod alone stopped at it).
    CHECK(has(csv_error(csv_header() + csv_line("0.5x")), "'0.5x' is not a number"));
    // /dev/zero: one endless line of NUL bytes; refused after kDeviceCsvMaxLine bytes, not 2 GB later.
    if (fs::exists("/dev/zero")) {
        const std::string e = error_of([] { sparsepose::runtime::read_device_csv("/dev/zero"); });
        CHECK(has(e, "track input /dev/zero:1: line longer than 65536 bytes"));
    }
}

TEST_CASE("bad input: strict JSON: duplicate keys, deep nesting, invalid UTF-8") {
    using namespace test_io_bad_input;
    using sparsepose::io::parse_json_strict;
    CHECK(has(error_of([] { parse_json_strict(R"({"a": 1, "b": {"c": 1, "c": 2}})", "x.json"); }),
              "x.json: duplicate key 'c' in b"));
    CHECK(has(error_of([] { parse_json_strict(R"({"a": 1, "a": 1})", "x.json"); }), "duplicate key 'a' in the top-level object"));
    CHECK(has(error_of([] { parse_json_strict(R"({"l": [{"k": 1}, {"k": 1, "k": 2}]})", "x.json"); }),
              "duplicate key 'k' in l[1]"));
    const std::string deep = std::string(100000, '[') + std::string(100000, ']');
    CHECK(has(error_of([&] { parse_json_strict(deep, "deep.json"); }), "deep.json: nested deeper than 64 levels"));
    CHECK(has(error_of([] { parse_json_strict("{\"a\": \"\xff\"}", "u.json"); }), "u.json: not valid JSON"));
    CHECK(parse_json_strict(R"({"a": [1, {"b": 2}], "c": {"a": 3}})", "ok.json")["c"]["a"] == 3);
}

TEST_CASE("bad input: duplicate keys in a config and in a split file") {
    using namespace test_io_bad_input;
    const std::string dir = tmp_dir("dup");
    std::ifstream in(SPARSEPOSE_SOURCE_DIR "/configs/tiny.json");
    std::string cfg((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    REQUIRE(cfg.find("\"d_model\": 16,") != std::string::npos);
    cfg.replace(cfg.find("\"d_model\": 16,"), 14, "\"d_model\": 16, \"d_model\": 32,");
    CHECK(has(error_of([&] { sparsepose::model::read_config(write(dir + "/cfg.json", cfg)); }),
              "cfg.json: duplicate key 'd_model' in model.prior"));
    const std::string split = write(dir + "/split.json", R"({"train": ["a.npz"], "validation": [], "test": [], "train": ["b.npz"]})");
    CHECK(has(error_of([&] { sparsepose::data::read_split(split); }), "split.json: duplicate key 'train'"));
}

TEST_CASE("bad input: config sizes beyond the documented limits name the key (no std::bad_alloc)") {
    using namespace test_io_bad_input;
    std::ifstream in(SPARSEPOSE_SOURCE_DIR "/configs/tiny.json");
    const nlohmann::json base = nlohmann::json::parse(in);
    auto err = [&](const std::string& pointer, const nlohmann::json& v) {
        nlohmann::json j = base;
        j[nlohmann::json::json_pointer(pointer)] = v;
        return error_of([&] { sparsepose::model::parse_config(j, "big.json"); });
    };
    CHECK(has(err("/model/prior/d_model", 1000000000), "big.json: model.prior.d_model: 1000000000 is more than the limit of 4096"));
    CHECK(has(err("/model/prior/feedforward", 2000000000), "model.prior.feedforward: 2000000000 is more than the limit of 16384"));
    CHECK(has(err("/model/sparse/layers", 1000000), "model.sparse.layers: 1000000 is more than the limit of 64"));
    CHECK(has(err("/window", 100000), "big.json: window: 100000 must be in [2, 1024]"));
    CHECK(has(err("/model/sequence/hidden", 100000), "model.sequence.hidden: 100000 is more than the limit of 4096"));
    // Each field within its limit, together far too large: the parameter estimate refuses it.
    nlohmann::json j = base;
    for (const char* m : {"prior", "sparse"}) {
        j["model"][m]["d_model"] = 4096;
        j["model"][m]["feedforward"] = 16384;
        j["model"][m]["layers"] = 64;
    }
    CHECK(has(error_of([&] { sparsepose::model::parse_config(j, "big.json"); }), "parameters, more than the limit"));
}

TEST_CASE("bad input: a predictions index with fps -5 is an error, not 30") {
    using namespace test_io_bad_input;
    const std::string dir = tmp_dir("index_fps");
    write(dir + "/index.json", R"({"sequences": [{"file": "a.npz", "fps": -5}]})");
    const std::string e = error_of([&] { sparsepose::io::detail::predictions_index_fps(dir + "/a.npz"); });
    CHECK(has(e, "index.json: the entry of 'a.npz' has fps -5; expected a frame rate in (0, 1000]"));
    write(dir + "/index.json", R"({"sequences": [{"file": "a.npz", "fps": 60}]})");
    CHECK(sparsepose::io::detail::predictions_index_fps(dir + "/a.npz") == 60);
    CHECK(sparsepose::io::detail::predictions_index_fps(dir + "/other.npz") == 30);  // no entry: the default
}

TEST_CASE("bad input: a non-UTF-8 viewer title is refused (it would make an invalid page)") {
    using namespace test_io_bad_input;
    sparsepose::io::ViewerMotion m;
    m.names = {"a"};
    m.parents = {-1};
    m.frames = 1;
    m.fps = 30;
    m.positions = {0, 0, 0};
    m.source = "pred\xff.bvh";  // a path need not be UTF-8: shown escaped
    const sparsepose::io::ViewerPair pair = sparsepose::io::match_viewer_motions(m, m);
    CHECK(has(error_of([&] { sparsepose::io::viewer_html(pair, "t\xc3"); }), "viewer: the title 't\\xc3' is not valid UTF-8"));
    const std::string page = sparsepose::io::viewer_html(pair, "ok");
    CHECK(has(page, "pred\\\\xff.bvh"));  // JSON-escaped backslash
    CHECK(sparsepose::io::is_valid_utf8(page));
}
