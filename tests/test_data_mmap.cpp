// The memory-mapped dataset (data/dataset.hpp view(), io/mapped_file.hpp) and the streamed safetensors
// writer (io/safetensors.hpp SafetensorsStreamWriter, SafetensorsFile::map) that training uses for data
// larger than RAM. Expected values: the copy path (load(), which decodes the little-endian bytes itself),
// the hand-made values written here (value = 1000 * sequence + 10 * frame + column), and the in-memory
// SafetensorsWriter / reader.
#include <doctest/doctest.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <sparsepose/data/dataset.hpp>
#include <sparsepose/data/dataset_writer.hpp>
#include <sparsepose/io/mapped_file.hpp>
#include <sparsepose/io/safetensors.hpp>
#include <sparsepose/io/safetensors_writer.hpp>
#include <string>
#include <vector>

#include "test_util.hpp"

namespace test_data_mmap {
using namespace sparsepose_test;
using namespace sparsepose;
using namespace sparsepose::data;
namespace fs = std::filesystem;

namespace {
std::string tmp_dir(const std::string& name) {
    const std::string d = fresh_temp_dir("test_mmap", name);
    fs::remove_all(d);
    return d;
}
float value(int64_t seq, int64_t frame, int64_t col) { return static_cast<float>(1000 * seq + 10 * frame + col); }
std::vector<float> fill(int64_t seq, int64_t frames, int64_t width) {
    std::vector<float> v(static_cast<size_t>(frames * width));
    for (int64_t t = 0; t < frames; ++t)
        for (int64_t c = 0; c < width; ++c) v[static_cast<size_t>(t * width + c)] = value(seq, t, c);
    return v;
}
// Sequences of the given lengths, all in the train split.
void write_dataset(const std::string& dir, const std::vector<int64_t>& lengths) {
    DatasetWriter w(dir, {{"fps", 30.0}});
    for (size_t s = 0; s < lengths.size(); ++s) {
        const int64_t T = lengths[s];
        const auto si = static_cast<int64_t>(s);
        SequenceRecord r;
        r.name = "seq" + std::to_string(s);
        r.split = "train";
        r.frames = T;
        r.fps = 30.0;
        const auto sparse = fill(si, T, 54), rot = fill(si, T, 132), tr = fill(si, T, 3), jt = fill(si, T, 66);
        w.add(r, {{"sparse", {T, 54}, sparse.data()},
                  {"rot6d", {T, 22, 6}, rot.data()},
                  {"trans", {T, 3}, tr.data()},
                  {"joints", {T, 22, 3}, jt.data()}});
    }
    w.finish();
}
}  // namespace

TEST_CASE("memory-mapped dataset: views hold exactly the bytes of the copies, point into the mapping, outlive the Dataset") {
    const std::string dir = tmp_dir("views");
    write_dataset(dir, {5, 70, 3});
    std::vector<SequenceData> views;
    {
        const Dataset ds = Dataset::open(dir);
        const auto& file = ds.data_file();
        REQUIRE(file != nullptr);
        CHECK(file->size() == fs::file_size(dir + "/sequences.bin"));
#if SPARSEPOSE_HAVE_MMAP
        CHECK(file->mapped());
#endif
        for (int64_t i = 0; i < ds.size(); ++i) {
            const SequenceData v = ds.view(i), c = ds.load(i);
            CHECK(v.mapping == file);
            CHECK(v.owned.empty());
            CHECK(c.mapping == nullptr);
            REQUIRE(v.arrays.size() == c.arrays.size());
            for (const auto& [name, a] : v.arrays) {
                const ArrayView& b = c.array(name);
                REQUIRE(a.size() == b.size());
                CHECK(std::memcmp(a.data(), b.data(), 4 * a.size()) == 0);
                CHECK(file->contains(a.data()));
                CHECK(file->contains(a.data() + a.size() - 1));
                CHECK_FALSE(file->contains(b.data()));  // the copy is elsewhere
                // Right where the index says.
                CHECK(reinterpret_cast<const unsigned char*>(a.data()) == file->data() + v.record.arrays.at(name).offset);
            }
            views.push_back(v);
        }
        CHECK(ds.view_split("train").size() == 3);
    }
    // The Dataset is gone; the views keep the mapping alive (hand-made values).
    CHECK(views[1].array("rot6d")[69 * 132 + 131] == value(1, 69, 131));
    CHECK(views[2].array("joints")[2 * 66 + 5] == value(2, 2, 5));
    CHECK(views[0].array("trans").to_vector() == fill(0, 5, 3));
    CHECK(has(error_of([&] { views[0].array("velocity"); }), "no array 'velocity'"));
    fs::remove_all(dir);
}

TEST_CASE("memory-mapped dataset: a flipped byte fails the CRC, a file truncated after open is refused, as for copies") {
    const std::string dir = tmp_dir("damage");
    write_dataset(dir, {4, 4, 4});
    const Dataset ds = Dataset::open(dir);
    const uint64_t at = ds.record(1).arrays.at("trans").offset + 2;
    char old = 0;
    {
        std::fstream f(dir + "/sequences.bin", std::ios::in | std::ios::out | std::ios::binary);
        f.seekg(static_cast<std::streamoff>(at));
        f.get(old);
        f.seekp(static_cast<std::streamoff>(at));
        f.put(static_cast<char>(old ^ 0x40));
    }
    // The mapping shares the page cache with the write: the damage is seen, with the copy path's message.
    CHECK(ds.view(0).frames() == 4);
    const std::string e = error_of([&] { ds.view(1); });
    CHECK(has(e, "dataset " + dir + ": sequence 'seq1' fails its CRC-32 check"));
    CHECK(e == error_of([&] { ds.load(1); }));
    {
        std::fstream f(dir + "/sequences.bin", std::ios::in | std::ios::out | std::ios::binary);
        f.seekp(static_cast<std::streamoff>(at));
        f.put(old);
    }
    CHECK(ds.view(1).frames() == 4);
    // Truncated while mapped: touching the lost pages would be SIGBUS; the reader's read fails first.
    fs::resize_file(dir + "/sequences.bin", ds.record(2).arrays.at("sparse").offset);
    CHECK(has(error_of([&] { ds.view(2); }), "dataset " + dir + ": cannot read sequence 'seq2'"));
    CHECK(has(error_of([&] { ds.load(2); }), "cannot read sequence 'seq2'"));
    CHECK(has(error_of([&] { Dataset::open(dir); }), "the index says"));
    fs::remove_all(dir);
}

TEST_CASE("mapped file: bytes, contains, read (not through the mapping), errors name the file") {
    const std::string dir = fresh_temp_dir("test_mmap", "file");
    const std::string path = dir + "/f.bin";
    std::vector<unsigned char> bytes(3 * 4096 + 17);
    for (size_t i = 0; i < bytes.size(); ++i) bytes[i] = static_cast<unsigned char>(i * 7 + 3);
    std::ofstream(path, std::ios::binary).write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
    const auto f = io::MappedFile::open(path, "test");
    REQUIRE(f->size() == bytes.size());
    CHECK(std::memcmp(f->data(), bytes.data(), bytes.size()) == 0);
    CHECK(f->contains(f->data() + bytes.size() - 1));
    CHECK_FALSE(f->contains(f->data() + bytes.size()));
    std::vector<unsigned char> part(5000);
    REQUIRE(f->read(100, part.size(), part.data()));
    CHECK(std::memcmp(part.data(), bytes.data() + 100, part.size()) == 0);
    CHECK(f->read(bytes.size(), 0, part.data()));
    CHECK_FALSE(f->read(bytes.size() - 4, 5, part.data()));  // past the end
    fs::resize_file(path, 4096);                               // truncated while open: the read says so
    CHECK_FALSE(f->read(4000, 200, part.data()));
    CHECK(f->read(0, 4096, part.data()));
    CHECK(has(error_of([&] { io::MappedFile::open(dir + "/missing.bin", "dataset X"); }), "dataset X: cannot open '"));
    std::ofstream(dir + "/empty.bin").close();
    CHECK(io::MappedFile::open(dir + "/empty.bin", "e")->size() == 0);
    fs::remove_all(dir);
}

TEST_CASE("safetensors stream writer: values appended in pieces read back (copy and mapped), errors leave no file") {
    const std::string dir = fresh_temp_dir("test_mmap", "stream");
    const std::string path = dir + "/s.safetensors";
    std::vector<float> a(2 * 3 * 5), b(7);
    for (size_t i = 0; i < a.size(); ++i) a[i] = 0.5f * static_cast<float>(i) - 3.0f;
    for (size_t i = 0; i < b.size(); ++i) b[i] = -1.25f * static_cast<float>(i);
    {
        io::SafetensorsStreamWriter w(path, {{"train.0", {2, 3, 5}}, {"train.10", {7}}, {"empty", {0, 4}}},
                                      {{"format", "x"}});
        w.append(a.data(), 11);  // a piece of "train.0"
        w.append(a.data() + 11, 19);
        w.append(b.data(), 7);
        w.finish();
    }
    CHECK_FALSE(fs::exists(path + ".tmp"));
    for (bool mapped : {false, true}) {
        const io::SafetensorsFile f = mapped ? io::SafetensorsFile::map(path) : io::SafetensorsFile::open(path);
        CHECK(f.metadata("format") == "x");
        const Tensor<float> ta = f.tensor<float>("train.0"), tb = f.tensor<float>("train.10");
        CHECK(ta.shape() == Shape{2, 3, 5});
        CHECK(std::vector<float>(ta.data(), ta.data() + ta.numel()) == a);
        CHECK(std::vector<float>(tb.data(), tb.data() + tb.numel()) == b);
        CHECK(f.tensor<float>("empty").shape() == Shape{0, 4});
        const float* v = f.f32_view("train.10");
        REQUIRE(v != nullptr);
        CHECK(std::vector<float>(v, v + 7) == b);
    }
    // The same tensors through the in-memory writer read back the same (only the data order may differ).
    {
        io::SafetensorsWriter w;
        w.add("train.0", a.data(), Shape{2, 3, 5}, io::DType::F32);
        const io::SafetensorsFile f = io::SafetensorsFile::from_bytes(w.to_bytes(), "mem");
        const io::SafetensorsFile g = io::SafetensorsFile::map(path);
        CHECK(std::memcmp(f.f32_view("train.0"), g.f32_view("train.0"), 4 * a.size()) == 0);
    }
    // Too many values, too few, abandoned: the previous file stays, no temporary file is left.
    const auto before = fs::file_size(path);
    {
        io::SafetensorsStreamWriter w(path, {{"t", {3}}}, {});
        CHECK(has(error_of([&] { w.append(b.data(), 4); }), "4 values is more than the 3 declared"));
        w.append(b.data(), 2);
        CHECK(has(error_of([&] { w.finish(); }), "2 of 3 values written"));
    }
    { io::SafetensorsStreamWriter w(path, {{"t", {3}}}, {}); }
    CHECK_FALSE(fs::exists(path + ".tmp"));
    CHECK(fs::file_size(path) == before);
    CHECK(has(error_of([&] { io::SafetensorsStreamWriter(path, {{"t", {1}}, {"t", {2}}}, {}); }), "duplicate tensor name 't'"));
    // A truncated file is refused by the mapped reader with the reader's message.
    fs::resize_file(path, before - 4);
    CHECK(has(error_of([&] { io::SafetensorsFile::map(path); }), "safetensors '" + path + "'"));
    fs::remove_all(dir);
}

}  // namespace test_data_mmap
