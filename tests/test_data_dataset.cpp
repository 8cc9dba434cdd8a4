// data/split.hpp, data/dataset_writer.hpp, data/dataset.hpp, data/windows.hpp: split files, the dataset
// format round trip, its corruption errors, and windows / batches. Expected values are hand-derived
// from the synthetic sequences written here (value = 1000 * sequence + 10 * frame + column).
#include <doctest/doctest.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <fstream>
#include <sparsepose/data/causal_windows.hpp>
#include <sparsepose/data/dataset.hpp>
#include <sparsepose/data/dataset_writer.hpp>
#include <sparsepose/data/split.hpp>
#include <sparsepose/data/windows.hpp>
#include <string>
#include "test_util.hpp"

namespace test_data_dataset {
using namespace sparsepose_test;

using namespace sparsepose;
using namespace sparsepose::data;
namespace fs = std::filesystem;

namespace {
bool has(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }
// An empty path for a dataset directory (the writer creates it).
std::string tmp_dir(const std::string& name) {
    const std::string d = fresh_temp_dir("test_dataset", name);
    fs::remove_all(d);
    return d;
}
float value(int64_t seq, int64_t frame, int64_t col) { return static_cast<float>(1000 * seq + 10 * frame + col); }
std::vector<float> fill(int64_t seq, int64_t frames, int64_t width) {
    std::vector<float> v(static_cast<size_t>(frames * width));
    for (int64_t t = 0; t < frames; ++t)
        for (int64_t c = 0; c < width; ++c) v[static_cast<size_t>(t * width + c)] = value(seq, t, c % 10);
    return v;
}
// Writes sequences of the given lengths; sequence s goes to split s % 3.
void write_dataset(const std::string& dir, const std::vector<int64_t>& lengths) {
    DatasetWriter w(dir, {{"fps", 30.0}});
    for (size_t s = 0; s < lengths.size(); ++s) {
        const int64_t T = lengths[s];
        const auto si = static_cast<int64_t>(s);
        SequenceRecord r;
        r.name = "seq" + std::to_string(s);
        r.split = kSplitNames[s % 3];
        r.frames = T;
        r.fps = 30.0;
        r.model = "smplh";
        r.gender = "female";
        r.betas = {0.5, -1.0};
        r.source_fps = 120.0;
        r.source_frames = 4 * T;
        const auto sparse = fill(si, T, 54), rot = fill(si, T, 132), tr = fill(si, T, 3), jt = fill(si, T, 66);
        w.add(r, {{"sparse", {T, 54}, sparse.data()},
                  {"rot6d", {T, 22, 6}, rot.data()},
                  {"trans", {T, 3}, tr.data()},
                  {"joints", {T, 22, 3}, jt.data()}});
    }
    w.finish();
}
void patch_index(const std::string& dir, const std::function<void(nlohmann::json&)>& f) {
    nlohmann::json j;
    {
        std::ifstream in(dir + "/dataset.json");
        in >> j;
    }
    f(j);
    std::ofstream(dir + "/dataset.json") << j.dump();
}
}  // namespace

TEST_CASE("split: parse, duplicates, unknown lists, assignment errors") {
    const nlohmann::json j = {{"about", "x"}, {"train", {"a.npz", "p.npz:s1"}}, {"validation", {"b.npz"}}, {"test", nlohmann::json::array()}};
    Split s = parse_split(j, "t.json");
    CHECK(s.split_of.at("p.npz:s1") == "train");
    CHECK(s.lists.at("validation") == std::vector<std::string>{"b.npz"});
    CHECK(assign_split(s, {"b.npz", "a.npz", "p.npz:s1"}, Unlisted::error, "t.json") ==
          std::vector<std::string>{"validation", "train", "train"});
    // Unlisted sequence: an error naming it, or train with Unlisted::train.
    auto e = error_of([&] { assign_split(s, {"a.npz", "b.npz", "p.npz:s1", "c.npz"}, Unlisted::error, "t.json"); });
    CHECK(has(e, "1 sequence(s) of the input are not in the split t.json (add them, or pass --unlisted train or --unlisted skip): c.npz"));
    CHECK(assign_split(s, {"a.npz", "b.npz", "p.npz:s1", "c.npz"}, Unlisted::train, "t.json")[3] == "train");
    // A split name absent from the input is always an error.
    e = error_of([&] { assign_split(s, {"a.npz", "b.npz"}, Unlisted::train, "t.json"); });
    CHECK(has(e, "1 name(s) of the split t.json were not found in the input (check --input and --root, or pass --missing warn): p.npz:s1"));
    CHECK(has(error_of([&] { parse_split({{"train", {"a", "b"}}, {"validation", {"a"}}, {"test", nlohmann::json::array()}}, "d.json"); }),
              "'a' appears in 'train' and again in 'validation'"));
    CHECK(has(error_of([&] { parse_split({{"train", nlohmann::json::array()}, {"test", nlohmann::json::array()}}, "m.json"); }), "missing list 'validation'"));
    CHECK(has(error_of([&] { parse_split({{"train", nlohmann::json::array()}, {"validation", nlohmann::json::array()}, {"test", nlohmann::json::array()}, {"tset", {"x"}}}, "u.json"); }),
              "unknown list 'tset'"));
    CHECK(has(error_of([&] { parse_split({{"train", {1}}, {"validation", nlohmann::json::array()}, {"test", nlohmann::json::array()}}, "n.json"); }),
              "train[0] is not a string"));
    CHECK(has(error_of([] { read_split("/nonexistent/split.json"); }), "cannot open"));
}

TEST_CASE("split: the bundled default split names 398 sequences once each") {
    Split s = read_split(SPARSEPOSE_SOURCE_DIR "/data/splits/default.json");
    CHECK(s.lists.at("train").size() == 351);  // counted with Python's json module
    CHECK(s.lists.at("validation").size() == 17);
    CHECK(s.lists.at("test").size() == 30);
    CHECK(s.split_of.size() == 398);
}

TEST_CASE("dataset: write, reopen, load every array bit-exact") {
    const std::string dir = tmp_dir("roundtrip");
    write_dataset(dir, {5, 70, 1, 3});
    CHECK(fs::exists(dir + "/dataset.json"));
    CHECK_FALSE(fs::exists(dir + "/dataset.json.part"));
    Dataset ds = Dataset::open(dir);
    REQUIRE(ds.size() == 4);
    CHECK(ds.fps() == 30.0);
    CHECK(ds.indices("train") == std::vector<int64_t>{0, 3});
    CHECK(ds.indices("validation") == std::vector<int64_t>{1});
    CHECK(ds.index().at("split").at("test") == nlohmann::json{"seq2"});
    CHECK(ds.index().at("totals").at("frames") == 79);
    CHECK(ds.find("seq1") == 1);
    CHECK(ds.find("nope") == -1);
    SequenceData s = ds.load(1);
    CHECK(s.record.frames == 70);
    CHECK(s.record.betas == std::vector<double>{0.5, -1.0});
    CHECK(s.record.source_frames == 280);
    CHECK(s.array("rot6d")[69 * 132 + 131] == value(1, 69, 1));
    CHECK(s.array("joints")[3] == value(1, 0, 3));
    CHECK(s.width("rot6d") == 132);
    for (const auto& [k, a] : s.record.arrays) CHECK(a.offset % 64 == 0);
    CHECK(ds.load_split("train").size() == 2);
    CHECK(has(error_of([&] { ds.indices("dev"); }), "unknown split 'dev'"));
    CHECK(has(error_of([&] { ds.load(4); }), "outside [0, 4)"));
    CHECK(has(error_of([&] { s.array("velocity"); }), "no array 'velocity'"));
    fs::remove_all(dir);
}

TEST_CASE("dataset: a writer that does not finish leaves nothing behind") {
    const std::string dir = tmp_dir("unfinished");
    {
        DatasetWriter w(dir, {});
        std::vector<float> v(54);
        SequenceRecord r;
        r.name = "x";
        r.split = "train";
        r.frames = 1;
        r.fps = 30;
        w.add(r, {{"sparse", {1, 54}, v.data()}});
        CHECK(has(error_of([&] { w.add(r, {{"sparse", {2, 54}, v.data()}}); }), "has 2 rows; the sequence has 1 frames"));
        r.split = "dev";
        CHECK(has(error_of([&] { w.add(r, {}); }), "has split 'dev'"));
    }
    CHECK_FALSE(fs::exists(dir));  // the writer created the directory, so it removed it again
}

TEST_CASE("dataset errors: corrupt data fails the CRC") {
    const std::string dir = tmp_dir("crc");
    write_dataset(dir, {4, 4});
    Dataset ds = Dataset::open(dir);
    {
        std::fstream f(dir + "/sequences.bin", std::ios::in | std::ios::out | std::ios::binary);
        f.seekp(static_cast<std::streamoff>(ds.record(1).arrays.at("trans").offset + 2));
        f.put('\x7f');
    }
    CHECK(ds.load(0).frames() == 4);
    CHECK(has(error_of([&] { ds.load(1); }), "sequence 'seq1' fails its CRC-32 check"));
    fs::remove_all(dir);
}
TEST_CASE("dataset errors: truncated data file") {
    const std::string dir = tmp_dir("trunc");
    write_dataset(dir, {4, 4});
    fs::resize_file(dir + "/sequences.bin", fs::file_size(dir + "/sequences.bin") - 10);
    CHECK(has(error_of([&] { Dataset::open(dir); }), "the index says"));
    fs::remove_all(dir);
}
TEST_CASE("dataset errors: not a dataset, wrong version, bad records") {
    CHECK(has(error_of([] { Dataset::open("/nonexistent_dir"); }), "not a prepared dataset?"));
    const std::string dir = tmp_dir("version");
    write_dataset(dir, {4});
    patch_index(dir, [](nlohmann::json& j) { j["version"] = 99; });
    CHECK(has(error_of([&] { Dataset::open(dir); }), "format version 99 is not supported"));
    patch_index(dir, [](nlohmann::json& j) { j["version"] = 1; j["sequences"][0]["arrays"]["rot6d"]["shape"] = {4, 22, 5}; });
    CHECK(has(error_of([&] { Dataset::open(dir); }), "array 'rot6d' has shape [4, 22, 5], expected [4, 22, 6]"));
    patch_index(dir, [](nlohmann::json& j) {
        j["sequences"][0]["arrays"]["rot6d"]["shape"] = {4, 22, 6};
        j["sequences"][0]["arrays"].erase("joints");
    });
    CHECK(has(error_of([&] { Dataset::open(dir); }), "lacks the array 'joints'"));
    patch_index(dir, [](nlohmann::json& j) { j["sequences"][0].erase("frames"); });
    CHECK(has(error_of([&] { Dataset::open(dir); }), "malformed sequence record"));
    std::ofstream(dir + "/dataset.json") << "{ not json";
    CHECK(has(error_of([&] { Dataset::open(dir); }), "not valid JSON"));
    fs::remove_all(dir);
}

TEST_CASE("windows: ends at every real frame with start padding, stride, no-padding mode") {
    // Sequences of 3 and 5 frames, windows of 4.
    auto w = cut_windows(std::vector<int64_t>{3, 5}, {4, 1, -1});
    REQUIRE(w.size() == 8);  // ends 0,1,2 and 0..4
    CHECK(w[0].sequence == 0);
    CHECK(w[0].end == 0);
    CHECK(w[3].sequence == 1);
    CHECK(w[7].end == 4);
    auto s2 = cut_windows(std::vector<int64_t>{3, 5}, {4, 2, -1});
    CHECK(s2.size() == 5);  // ends 0,2 and 0,2,4
    auto np = cut_windows(std::vector<int64_t>{3, 5}, {4, 1, 0});
    REQUIRE(np.size() == 2);  // the 3-frame sequence is too short; ends 3, 4
    CHECK(np[0].end == 3);
    auto p1 = cut_windows(std::vector<int64_t>{3, 5}, {4, 1, 1});
    CHECK(p1.size() == 4);  // ends 2 | 2, 3, 4
    CHECK(has(error_of([] { cut_windows(std::vector<int64_t>{3}, {4, 0, -1}); }), "stride 0"));
    CHECK(has(error_of([] { cut_windows(std::vector<int64_t>{3}, {4, 1, 4}); }), "max_padding 4 must be below"));
}

TEST_CASE("windows: batches repeat the first frame and mark padding") {
    const std::string dir = tmp_dir("batch");
    write_dataset(dir, {3, 6});
    Dataset ds = Dataset::open(dir);
    std::vector<SequenceData> seqs = {ds.load(0), ds.load(1)};
    auto w = cut_windows(seqs, {4, 1, -1});
    REQUIRE(w.size() == 9);
    Batch b = make_batch(seqs, w, 1, 5, 4);  // windows (0, end 1), (0, 2), (1, 0), (1, 1), (1, 2)
    CHECK(b.rot6d.shape() == Shape{5, 4, 132});
    CHECK(b.sparse.shape() == Shape{5, 4, 54});
    // Window 0: sequence 0 ending at frame 1 -> frames 0, 0, 0, 1.
    CHECK(b.trans.at({0, 0, 2}) == value(0, 0, 2));
    CHECK(b.trans.at({0, 2, 2}) == value(0, 0, 2));
    CHECK(b.trans.at({0, 3, 2}) == value(0, 1, 2));
    CHECK(b.real.at({0, 0}) == 0.0f);
    CHECK(b.real.at({0, 1}) == 0.0f);
    CHECK(b.real.at({0, 2}) == 1.0f);  // frame 0 itself is real
    CHECK(b.real.at({0, 3}) == 1.0f);
    // Window 4: sequence 1 ending at frame 2 -> frames 0, 0, 1, 2.
    CHECK(b.joints.at({4, 3, 65}) == value(1, 2, 5));
    CHECK(b.rot6d.at({4, 2, 7}) == value(1, 1, 7));
    CHECK(b.real.at({4, 0}) == 0.0f);
    CHECK(b.real.at({4, 1}) == 1.0f);
    CHECK(b.windows[4].sequence == 1);
    CHECK(has(error_of([&] { make_batch(seqs, w, 8, 2, 4); }), "outside the 9 windows"));
    std::vector<Window> bad = {{1, 6}};
    CHECK(has(error_of([&] { make_batch(seqs, bad, 0, 1, 4); }), "window end 6 is outside sequence 'seq1' (6 frames)"));
    fs::remove_all(dir);
}
}  // namespace test_data_dataset

TEST_CASE("causal_windows: window b ends at frame first + b, frames before 0 repeat frame 0 (checked by hand)") {
    using namespace sparsepose;
    Tensor<float> frames(Shape{4, 2});  // frame t = (10 t, 10 t + 1)
    for (int64_t t = 0; t < 4; ++t) {
        frames[t * 2] = static_cast<float>(10 * t);
        frames[t * 2 + 1] = static_cast<float>(10 * t + 1);
    }
    const Tensor<float> w = data::causal_windows(frames, 1, 3, 3);  // windows ending at 1, 2, 3
    REQUIRE(w.shape() == Shape{3, 3, 2});
    // ending at 1: frames 0 (padding of -1), 0, 1; at 2: 0, 1, 2; at 3: 1, 2, 3
    const float first_col[9] = {0, 0, 10, 0, 10, 20, 10, 20, 30};
    for (int i = 0; i < 9; ++i) {
        CHECK(w[i * 2] == first_col[i]);
        CHECK(w[i * 2 + 1] == first_col[i] + 1);
    }
    CHECK_THROWS_WITH(data::causal_windows(frames, 2, 3, 2), doctest::Contains("of a sequence of 4"));
    CHECK_THROWS_WITH(data::causal_windows(frames, 0, 1, 0), doctest::Contains("must be at least 1"));
}
