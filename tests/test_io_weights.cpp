// Safetensors reader/writer and ParameterStore save/load.
// Expected values: the handcrafted files of tests/data/bad_weights/ (make_bad_weights.py, one defect each),
// F16/BF16 bit patterns worked by hand from the IEEE formats, and the PyTorch-written fixture files of
// tests/data/fixtures/torch/ (plus the extra copies beside the repository when present).
#include <doctest/doctest.h>

#include <cstdlib>
#include <filesystem>
#include <sparsepose/io/safetensors.hpp>
#include <sparsepose/io/safetensors_writer.hpp>
#include <sparsepose/io/weights.hpp>
#include "test_util.hpp"

namespace test_io_weights {
using namespace sparsepose_test;

using namespace sparsepose;
using namespace sparsepose::io;
namespace fs = std::filesystem;

namespace {

std::string data_dir() { return test_data_dir().string(); }
std::string bad(const std::string& name) { return data_dir() + "/bad_weights/" + name + ".safetensors"; }

std::string temp_path(const std::string& name) {
    const fs::path dir = fs::temp_directory_path() / ("sparsepose_test_io_" + std::to_string(std::rand()));
    fs::create_directories(dir);
    return (dir / name).string();
}

// A raw file: 8-byte length + header (verbatim) + data.
std::string raw_file(const std::string& header, const std::string& data) {
    std::string out(8, '\0');
    io::detail::store_le(reinterpret_cast<unsigned char*>(&out[0]), header.size(), 8);
    return out + header + data;
}

std::string le_u16s(std::initializer_list<uint16_t> v) {
    std::string s;
    for (uint16_t x : v) {
        s.push_back(static_cast<char>(x & 0xff));
        s.push_back(static_cast<char>(x >> 8));
    }
    return s;
}

template <class T>
void fill_store(nn::ParameterStore<T>& s) {
    s.add("layers.0.linear1.weight", Shape{3, 4});
    s.add("layers.0.linear1.bias", Shape{3});
    s.add("norm.weight", Shape{5});
    s.add("scalar", Shape{});
    s.finalize();
    // Values that are not short decimals, so a lossy text or float round trip would show.
    for (int64_t i = 0; i < s.values().numel(); ++i)
        s.values()[i] = static_cast<T>(std::sin(1.0 + 0.7 * static_cast<double>(i)) / 3.0);
    s.values()[2] = std::numeric_limits<T>::denorm_min();
    s.values()[3] = -std::numeric_limits<T>::max();
}

}  // namespace

TEST_CASE("every handcrafted bad weights file is rejected with its own message naming file and tensor") {
    struct Expect {
        const char* file;
        std::vector<std::string> parts;
    };
    const std::vector<Expect> cases = {
        {"too_short", {"5 bytes", "shorter than the 8-byte"}},
        {"header_over_limit", {"header length 200000000", "100 MB"}},
        {"header_past_end", {"header length 4096", "larger than the rest of the file"}},
        {"header_not_json", {"not valid JSON"}},
        {"header_not_object", {"not a JSON object"}},
        {"duplicate_name", {"duplicate tensor name 'w'"}},
        {"unknown_dtype", {"tensor 'w'", "unknown or unsupported dtype 'Q4_K'"}},
        {"shape_overflow", {"tensor 'w'", "overflows 64 bits"}},
        {"size_mismatch", {"tensor 'w'", "needs 24 bytes", "[0, 20] hold 20"}},
        {"overlap", {"tensor 'b'", "overlap tensor 'w'"}},
        {"hole", {"tensor 'b'", "a hole of 4 bytes", "'w' ends at 24"}},
        {"data_past_end", {"tensor 'b'", "run past the end of the data", "28 bytes"}},
        {"trailing_bytes", {"8 trailing bytes", "'w'"}},
        {"metadata_not_string", {"__metadata__ value of 'layers' must be a string", "number"}},
        {"bad_offsets", {"tensor 'w'", "end before they begin"}},
        {"negative_dim", {"tensor 'w'", "non-negative integers"}},
    };
    for (const auto& c : cases) {
        CAPTURE(c.file);
        const std::string msg = error_of([&] { SafetensorsFile::open(bad(c.file)); });
        REQUIRE_MESSAGE(!msg.empty(), "no error for ", c.file);
        CHECK_MESSAGE(msg.find(std::string(c.file) + ".safetensors") != std::string::npos, msg);
        for (const auto& p : c.parts) CHECK_MESSAGE(msg.find(p) != std::string::npos, msg, " lacks ", p);
    }
    // The defects are derived from a file that is fine.
    SafetensorsFile good = SafetensorsFile::open(bad("good"));
    CHECK(good.names() == std::vector<std::string>{"w", "b"});
    CHECK(good.metadata("format") == "sparsepose");
    Tensor<double> w = good.tensor<double>("w");
    CHECK(w.shape() == Shape{2, 3});
    CHECK(w.at({1, 2}) == 6.0);
    CHECK(good.tensor<float>("b")[1] == -0.5f);
    CHECK(error_of([&] { good.tensor<float>("nope"); }).find("no tensor named 'nope'") != std::string::npos);
    CHECK(error_of([] { SafetensorsFile::open("no/such/file.safetensors"); }).find("cannot open") != std::string::npos);
}

TEST_CASE("duplicate keys are found at any level, and metadata must be an object of strings") {
    const std::string dup_meta =
        raw_file(R"({"__metadata__":{"a":"1","a":"2"},"w":{"dtype":"F32","shape":[],"data_offsets":[0,4]}})", "abcd");
    CHECK(error_of([&] { SafetensorsFile::from_bytes(dup_meta, "m.safetensors"); })
              .find("duplicate key 'a' inside '__metadata__'") != std::string::npos);
    // A repeated key inside a tensor entry (nlohmann would silently keep one shape).
    const std::string dup_field =
        raw_file(R"({"w":{"dtype":"F32","shape":[1],"shape":[],"data_offsets":[0,4]}})", "abcd");
    CHECK(error_of([&] { SafetensorsFile::from_bytes(dup_field, "f.safetensors"); }).find("duplicate key 'shape' inside 'w'") !=
          std::string::npos);
    const std::string meta_array = raw_file(R"({"__metadata__":["x"]})", "");
    CHECK(error_of([&] { SafetensorsFile::from_bytes(meta_array, "a.safetensors"); }).find("__metadata__ must be an object") !=
          std::string::npos);
    // Names that contain dots are tensor names too.
    const std::string dup_dotted = raw_file(
        R"({"a.b":{"dtype":"F32","shape":[],"data_offsets":[0,4]},"a.b":{"dtype":"F32","shape":[],"data_offsets":[4,8]}})",
        "abcdefgh");
    CHECK(error_of([&] { SafetensorsFile::from_bytes(dup_dotted, "d.safetensors"); }).find("duplicate tensor name 'a.b'") !=
          std::string::npos);
}

TEST_CASE("F16 and BF16 are read exactly (bit patterns from the IEEE formats)") {
    // F16: 1.0 = 0x3c00, -2.0 = 0xc000, smallest subnormal 2^-24 = 0x0001, largest subnormal 1023 * 2^-24 = 0x03ff,
    // 65504 = 0x7bff, +inf = 0x7c00, 1/3 rounded = 0x3555 = 0.333251953125.
    // BF16: 1.0 = 0x3f80, 3.140625 = 0x4049, -inf = 0xff80, 2^-133 (subnormal) = 0x0001.
    const std::string header =
        R"({"h":{"dtype":"F16","shape":[7],"data_offsets":[0,14]},"b":{"dtype":"BF16","shape":[2,2],"data_offsets":[14,22]}})";
    const std::string data = le_u16s({0x3c00, 0xc000, 0x0001, 0x03ff, 0x7bff, 0x7c00, 0x3555}) +
                             le_u16s({0x3f80, 0x4049, 0xff80, 0x0001});
    SafetensorsFile f = SafetensorsFile::from_bytes(raw_file(header, data), "half.safetensors");
    Tensor<double> h = f.tensor<double>("h");
    CHECK(h[0] == 1.0);
    CHECK(h[1] == -2.0);
    CHECK(h[2] == std::ldexp(1.0, -24));
    CHECK(h[3] == 1023.0 * std::ldexp(1.0, -24));
    CHECK(h[4] == 65504.0);
    CHECK(std::isinf(h[5]));
    CHECK(h[6] == 0.333251953125);
    Tensor<float> b = f.tensor<float>("b");
    CHECK(b.shape() == Shape{2, 2});
    CHECK(b[0] == 1.0f);
    CHECK(b[1] == 3.140625f);
    CHECK((std::isinf(b[2]) && b[2] < 0));
    CHECK(static_cast<double>(b[3]) == std::ldexp(1.0, -133));
    // An F16 NaN stays a NaN.
    SafetensorsFile n = SafetensorsFile::from_bytes(
        raw_file(R"({"h":{"dtype":"F16","shape":[1],"data_offsets":[0,2]}})", le_u16s({0x7e00})), "nan.safetensors");
    CHECK(std::isnan(n.tensor<double>("h")[0]));
}

TEST_CASE("an F64 value beyond float range is an error when read as float, not a silent inf") {
    SafetensorsWriter w;
    w.add("big", Tensor<double>::from(Shape{2}, {1.0, 1e300}));
    SafetensorsFile f = SafetensorsFile::from_bytes(w.to_bytes(), "big.safetensors");
    CHECK(f.tensor<double>("big")[1] == 1e300);
    const std::string msg = error_of([&] { f.tensor<float>("big"); });
    CHECK(msg.find("tensor 'big' element 1") != std::string::npos);
    CHECK(msg.find("does not fit in float") != std::string::npos);
}

TEST_CASE("files we write follow the safetensors rules exactly") {
    SafetensorsWriter w;
    w.set_metadata("note", "hello");
    w.add("zeta", Tensor<float>::full(Shape{3}, 1.5f));           // F32
    w.add("alpha", Tensor<double>::full(Shape{2, 2}, -0.25));     // F64
    w.add("mid", Tensor<double>::full(Shape{5}, 2.0), DType::F32);  // converted to F32
    w.add("empty", Tensor<float>(Shape{0, 4}));
    CHECK(error_of([&] { w.add("zeta", Tensor<float>(Shape{1})); }).find("duplicate tensor name 'zeta'") != std::string::npos);
    CHECK(error_of([&] { w.add("__metadata__", Tensor<float>(Shape{1})); }).find("reserved") != std::string::npos);
    CHECK(error_of([&] { w.add("h", Tensor<float>(Shape{1}), DType::F16); }).find("not supported") != std::string::npos);
    const std::string bytes = w.to_bytes();

    // Independent parse of the layout.
    const uint64_t n = io::detail::load_le(reinterpret_cast<const unsigned char*>(bytes.data()), 8);
    CHECK(n % 8 == 0);
    const std::string header = bytes.substr(8, n);
    CHECK(header.front() == '{');
    const size_t last = header.find_last_not_of(' ');
    CHECK(header[last] == '}');
    CHECK(header.size() - last - 1 < 8);
    const auto j = nlohmann::json::parse(header);
    CHECK(j["__metadata__"]["note"] == "hello");
    // Order: largest dtype first, then by name; offsets contiguous from 0; the data ends the file.
    const std::vector<std::pair<std::string, std::vector<uint64_t>>> expect = {
        {"alpha", {0, 32}}, {"empty", {32, 32}}, {"mid", {32, 52}}, {"zeta", {52, 64}}};
    for (const auto& e : expect) {
        CAPTURE(e.first);
        CHECK(j[e.first]["data_offsets"].get<std::vector<uint64_t>>() == e.second);
    }
    CHECK(j["alpha"]["dtype"] == "F64");
    CHECK(j["mid"]["dtype"] == "F32");
    CHECK(j["empty"]["shape"] == nlohmann::json::array({0, 4}));
    CHECK(bytes.size() == 8 + n + 64);
    // Little-endian data: alpha[0] = -0.25 = 0xbfd0000000000000.
    CHECK(io::detail::load_le(reinterpret_cast<const unsigned char*>(bytes.data()) + 8 + n, 8) == 0xbfd0000000000000ull);

    SafetensorsFile f = SafetensorsFile::from_bytes(bytes, "mem");
    CHECK(f.tensor<double>("mid")[4] == 2.0);
    CHECK(f.tensor<float>("empty").shape() == Shape{0, 4});
}

TEST_CASE("save_weights / load_weights round trip is exact (float and double) and carries the config") {
    auto round_trip = [](auto tag) {
        using T = decltype(tag);
        nn::ParameterStore<T> a, b;
        fill_store(a);
        b.add("layers.0.linear1.weight", Shape{3, 4});
        b.add("layers.0.linear1.bias", Shape{3});
        b.add("norm.weight", Shape{5});
        b.add("scalar", Shape{});
        b.finalize();
        const std::string path = temp_path("model.safetensors");
        const nlohmann::json config = {{"d_model", 512}, {"activation", "gelu"}};
        save_weights(path, a, config, {{"trained_on", "AMASS"}});
        WeightsInfo info = load_weights(path, b);
        CHECK(info.format == "sparsepose");
        CHECK(info.version == 1);
        CHECK(info.config == config);
        CHECK(info.metadata.at("trained_on") == "AMASS");
        for (int64_t i = 0; i < a.values().numel(); ++i) CHECK(a.values()[i] == b.values()[i]);
        CHECK(SafetensorsFile::open(path).entry("norm.weight").dtype == native_dtype<T>());
        fs::remove_all(fs::path(path).parent_path());
    };
    round_trip(float{});
    round_trip(double{});
    nn::ParameterStore<float> s;
    fill_store(s);
    CHECK(error_of([&] { save_weights(temp_path("x.safetensors"), s, {}, {{"format", "x"}}); }).find("reserved") !=
          std::string::npos);
}

TEST_CASE("loading into a store reports every missing, unexpected and mis-shaped tensor in one message") {
    nn::ParameterStore<double> s;
    s.add("w", Shape{2, 3});
    s.add("b", Shape{2});
    s.finalize();
    s.values().fill(7.0);
    const std::string msg = error_of([&] { load_weights(bad("model_mismatch"), s); });
    CHECK(msg.find("model_mismatch.safetensors") != std::string::npos);
    CHECK(msg.find("missing 1 tensor(s): 'b' [2]") != std::string::npos);
    CHECK(msg.find("unexpected 1 tensor(s): 'extra' [2]") != std::string::npos);
    CHECK(msg.find("mis-shaped 1 tensor(s): 'w' (file [3, 2], model [2, 3])") != std::string::npos);
    // Nothing was written.
    CHECK(s.values()[0] == 7.0);
    // A NaN weight is rejected and leaves the store untouched.
    const std::string nan_msg = error_of([&] { load_weights(bad("nan_value"), s); });
    CHECK(nan_msg.find("tensor 'b' element 0") != std::string::npos);
    CHECK(nan_msg.find("not finite") != std::string::npos);
    CHECK(s.values()[0] == 7.0);
    CHECK(error_of([&] { load_weights(bad("future_version"), s); }).find("format_version 99 is newer") != std::string::npos);
    load_weights(bad("good"), s);
    CHECK(s.get("w").value.at({1, 0}) == 4.0);
    CHECK(s.get("b").value[1] == -0.5);
}

TEST_CASE("every PyTorch fixture file opens, and its params load into a store with prefix 'param.'") {
    std::vector<std::string> dirs = {data_dir() + "/fixtures/torch"};
    const fs::path shared = fs::path(SPARSEPOSE_SOURCE_DIR) / ".." / "shared" / "fixtures" / "torch";
    if (fs::is_directory(shared)) dirs.push_back(shared.string());
    int opened = 0;
    for (const auto& dir : dirs) {
        for (const auto& de : fs::directory_iterator(dir)) {
            if (de.path().extension() != ".safetensors") continue;
            CAPTURE(de.path().string());
            SafetensorsFile f = SafetensorsFile::open(de.path().string());
            CHECK(f.has_metadata("case"));
            CHECK(f.has_metadata("module"));
            CHECK(!f.entries().empty());
            for (const auto& e : f.entries()) f.tensor<double>(e.name);
            ++opened;
        }
    }
    CHECK(opened >= 35);
    // linear_f32: every tensor F32; load its parameters through the prefix.
    SafetensorsFile lin = SafetensorsFile::open(data_dir() + "/fixtures/torch/linear_f32.safetensors");
    CHECK(lin.entry("param.weight").dtype == DType::F32);
    nn::ParameterStore<float> s;
    s.add("weight", Shape(lin.entry("param.weight").shape));
    s.add("bias", Shape(lin.entry("param.bias").shape));
    s.finalize();
    load_parameters(lin, s, "param.");
    CHECK(s.get("weight").value[0] == lin.tensor<float>("param.weight")[0]);
}
}  // namespace test_io_weights
