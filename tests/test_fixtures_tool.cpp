// The `sparsepose fixtures` tool and its runner registry (tools/cmd_fixtures.hpp, include/sparsepose/testing/).
// Reference numbers: the PyTorch 1.13 fixture files copied into tests/data/fixtures/torch/; derived cases
// (other shapes, fewer steps, renamed tensors) are rewritten from those files, so their expected values
// are still PyTorch's.
#include <doctest/doctest.h>

#include <cstdlib>
#include <filesystem>
#include <sstream>

#include "../tools/cmd_fixtures.hpp"
#include <sparsepose/io/safetensors_writer.hpp>
#include "test_util.hpp"

namespace test_fixtures_tool {
using namespace sparsepose_test;

using namespace sparsepose;
using namespace sparsepose::fixtures;
namespace fs = std::filesystem;

namespace {

std::string torch_dir() {
    return (test_data_dir() / "fixtures" / "torch").string();
}

struct Result {
    int code;
    std::string out, err;
};
Result run(const std::vector<std::string>& argv, const Registry& reg = fixture_registry()) {
    std::ostringstream out, err;
    const int code = cli::run_fixtures(argv, reg, out, err);
    return {code, out.str(), err.str()};
}

struct TempDir {
    fs::path path;
    TempDir() {
        path = fs::temp_directory_path() / ("sparsepose_test_fixtures_" + std::to_string(std::rand()) + "_" +
                                            std::to_string(reinterpret_cast<uintptr_t>(this)));
        fs::create_directories(path);
    }
    ~TempDir() {
        std::error_code ec;
        fs::remove_all(path, ec);
    }
    std::string file(const std::string& name) const { return (path / name).string(); }
};

// Writes a case: tensors (double, stored F64) and metadata.
void write_case(const std::string& path, const std::map<std::string, Tensor<double>>& tensors,
                const std::map<std::string, std::string>& meta) {
    io::SafetensorsWriter w;
    for (const auto& [k, v] : meta) w.set_metadata(k, v);
    for (const auto& [k, t] : tensors) w.add(k, t);
    w.write(path);
}

int count(const std::string& s, const std::string& what) {
    int n = 0;
    for (size_t p = s.find(what); p != std::string::npos; p = s.find(what, p + 1)) ++n;
    return n;
}

}  // namespace

TEST_CASE("fixtures: the optimizer, schedule and clipping cases pass in double and float") {
    const Result r = run({torch_dir(), "--dtype", "both", "--filter", "adam", "--filter", "steplr", "--filter",
                          "cosine_lr", "--filter", "clip_grad_norm"});
    INFO(r.out, r.err);
    CHECK(r.code == 0);
    // adam, adam_l2, adamw: 6 steps each; clip: 2 gradients + total norm; 2 schedules; times 2 dtypes.
    CHECK(r.out.find("46 passed, 0 failed") != std::string::npos);
    CHECK(count(r.out, " PASS") == 46);
    CHECK(r.out.find("adam_l2                           param.p.after_step5               float") != std::string::npos);
}

TEST_CASE("fixtures: a case that no runner knows is a FAIL row and exit 1") {
    TempDir dir;
    write_case(dir.file("mystery.safetensors"), {{"output.y", Tensor<double>::full(Shape{2}, 1.0)}},
               {{"case", "mystery"}, {"module", "no.such.Module"}, {"call", "y = f()"}, {"config", "{}"}});
    const Result r = run({dir.path.string(), "--dtype", "double"});
    CHECK(r.code == 1);
    CHECK(r.out.find("no runner knows module 'no.such.Module' with call 'y = f()'") != std::string::npos);
    CHECK(r.out.find("0 passed, 1 failed") != std::string::npos);
    // The same through the full tool set, alongside a case that passes.
    fs::copy_file(torch_dir() + "/steplr.safetensors", dir.file("steplr.safetensors"));
    const Result both = run({dir.path.string()});
    CHECK(both.code == 1);
    CHECK(both.out.find("2 passed, 2 failed") != std::string::npos);
}

TEST_CASE("fixtures: an empty directory, a missing one and a filter that matches nothing are exit 2") {
    TempDir dir;
    std::ofstream(dir.file("README.md")) << "no cases here\n";
    Result r = run({dir.path.string()});
    CHECK(r.code == 2);
    CHECK(r.err.find("no *.safetensors file") != std::string::npos);
    r = run({dir.file("does_not_exist")});
    CHECK(r.code == 2);
    r = run({torch_dir(), "--filter", "no_such_case_zz"});
    CHECK(r.code == 2);
    CHECK(r.err.find("matches the filter") != std::string::npos);
    CHECK_THROWS_AS(run({torch_dir(), "--dtype", "half"}), cli::UsageError);
    CHECK_THROWS_AS(run({}), cli::UsageError);
}

TEST_CASE("fixtures: shapes, step counts and tensor names come from the file") {
    TempDir dir;
    const Case adam = load_case(torch_dir() + "/adam.safetensors");
    // Adam is element-wise, so PyTorch's trajectory viewed as [2, 6] and cut after 4 steps is still exact.
    std::map<std::string, Tensor<double>> t;
    t["param.p.initial"] = adam.ref("param.p.initial").clone().reshape(Shape{2, 6});
    for (int s = 0; s < 4; ++s) {
        t["grad.step" + std::to_string(s)] = adam.ref("grad.step" + std::to_string(s)).clone().reshape(Shape{2, 6});
        t["param.p.after_step" + std::to_string(s)] = adam.ref("param.p.after_step" + std::to_string(s)).clone().reshape(Shape{2, 6});
    }
    write_case(dir.file("adam_2x6.safetensors"), t, adam.metadata);
    // A schedule over fewer epochs.
    const Case steplr = load_case(torch_dir() + "/steplr.safetensors");
    Tensor<double> lr25(Shape{25});
    for (int64_t e = 0; e < 25; ++e) lr25[e] = steplr.ref("output.lr")[e];
    write_case(dir.file("steplr_25.safetensors"), {{"output.lr", lr25}}, steplr.metadata);
    // Clipping with renamed gradients (any grad.<k>.before / .after pairs).
    const Case clip = load_case(torch_dir() + "/clip_grad_norm.safetensors");
    write_case(dir.file("clip_renamed.safetensors"),
               {{"grad.first.before", clip.ref("grad.a.before")}, {"grad.first.after", clip.ref("grad.a.after")},
                {"grad.second.before", clip.ref("grad.b.before")}, {"grad.second.after", clip.ref("grad.b.after")},
                {"output.total_norm", clip.ref("output.total_norm")}},
               clip.metadata);
    const Result r = run({dir.path.string(), "--dtype", "double"});
    INFO(r.out);
    CHECK(r.code == 0);
    CHECK(r.out.find("8 passed, 0 failed") != std::string::npos);
    CHECK(r.out.find("grad.second.after") != std::string::npos);
    CHECK(r.out.find("param.p.after_step4") == std::string::npos);

    // A wrong reference is caught: perturb one element of step 2 by 1e-6 relative.
    t["param.p.after_step2"][3] *= 1.0 + 1e-6;
    write_case(dir.file("adam_2x6.safetensors"), t, adam.metadata);
    const Result bad = run({dir.file("adam_2x6.safetensors"), "--dtype", "double"});
    CHECK(bad.code == 1);
    CHECK(bad.out.find("3 passed, 1 failed") != std::string::npos);
}

TEST_CASE("fixtures: unsupported optimizer options are a failure, not a silent pass") {
    TempDir dir;
    Case adam = load_case(torch_dir() + "/adam.safetensors");
    auto meta = adam.metadata;
    meta["config"] = R"({"lr": 0.01, "betas": [0.9, 0.999], "eps": 1e-08, "weight_decay": 0.0, "amsgrad": true})";
    write_case(dir.file("adam_ams.safetensors"), adam.tensors, meta);
    meta["config"] = R"({"lr": 0.01, "nesterov": true})";
    write_case(dir.file("adam_unknown_key.safetensors"), adam.tensors, meta);
    const Result r = run({dir.path.string(), "--dtype", "double"});
    CHECK(r.code == 1);
    CHECK(r.out.find("amsgrad is not implemented") != std::string::npos);
    CHECK(r.out.find("config key 'nesterov' is not supported") != std::string::npos);
}

TEST_CASE("fixtures registry: skipped reference tensors, runner errors, ambiguity, shapes, NaN and tolerances") {
    TempDir dir;
    write_case(dir.file("toy.safetensors"),
               {{"input.x", Tensor<double>::from(Shape{3}, {1, -2, 3})},
                {"output.y", Tensor<double>::from(Shape{3}, {2, -4, 6})},
                {"grad.input.x", Tensor<double>::from(Shape{3}, {2, 2, 2})},
                {"upstream.y", Tensor<double>::from(Shape{3}, {1, 1, 1})}},
               {{"case", "toy"}, {"module", "toy.double"}, {"call", "y = 2 x"}, {"config", "{}"}});
    const Case toy = load_case(dir.file("toy.safetensors"));
    auto accepts_toy = [](const Case& c) { return c.module == "toy.double"; };

    // A runner that compares the output only: the gradient row is added as a FAIL.
    Registry lazy;
    lazy.add({"lazy", accepts_toy, [](const Case& c, Precision p) {
                  Tensor<double> y = c.tensor<double>("input.x");
                  y.array() *= 2.0;
                  return std::vector<Row>{compare(c, "output.y", y, p)};
              }});
    auto rows = run_case(lazy, toy, Precision::Double);
    REQUIRE(rows.size() == 2);
    CHECK(rows[0].pass);
    CHECK(!rows[1].pass);
    CHECK(rows[1].tensor == "grad.input.x");
    CHECK(rows[1].note.find("not compared") != std::string::npos);

    // A full runner with the autograd helpers passes in both precisions.
    Registry full;
    full.add({"full", accepts_toy, [](const Case& c, Precision p) {
                  return with_precision(p, [&](auto tag) {
                      using T = decltype(tag);
                      Var<T> x = input_var<T>(c, "x");
                      Var<T> y = mul(x, Var<T>::constant(Tensor<T>::full(x.shape(), T(2))));
                      backward_upstream<T>(c, {{"y", y}});
                      std::vector<Row> out;
                      compare_outputs<T>(c, {{"y", y}}, p, out);
                      out.push_back(compare_input_grad(c, "x", x, p));
                      return out;
                  });
              }});
    for (Precision p : {Precision::Double, Precision::Float}) {
        rows = run_case(full, toy, p);
        REQUIRE(rows.size() == 2);
        CHECK(rows[0].pass);
        CHECK(rows[1].pass);
        CHECK(rows[1].error == 0.0);
    }

    // A runner that throws: one FAIL row with its message.
    Registry throwing;
    throwing.add({"boom", accepts_toy, [](const Case& c, Precision) -> std::vector<Row> {
                      c.ref("input.nope");
                      return {};
                  }});
    rows = run_case(throwing, toy, Precision::Double);
    REQUIRE(rows.size() == 1);
    CHECK(rows[0].note.find("runner 'boom' failed: fixture 'toy': no tensor 'input.nope'") != std::string::npos);

    // Two runners accept the case: a FAIL naming both.
    Registry twice;
    twice.add({"a", accepts_toy, [](const Case&, Precision) { return std::vector<Row>{}; }});
    twice.add({"b", accepts_toy, [](const Case&, Precision) { return std::vector<Row>{}; }});
    rows = run_case(twice, toy, Precision::Double);
    CHECK(rows.at(0).note == "several runners accept this case: a, b");
    CHECK_THROWS_AS(twice.add({"a", accepts_toy, [](const Case&, Precision) { return std::vector<Row>{}; }}), Error);

    // compare(): shape mismatch, NaN, and the two tolerances (error relative to max|ref| = 6).
    const Tensor<double>& ref = toy.ref("output.y");
    CHECK(compare("y", Tensor<double>(Shape{1, 3}), ref, Precision::Double).note == "shape: ours [1, 3], reference [3]");
    Tensor<double> nan = ref.clone();
    nan[1] = std::nan("");
    CHECK(!compare("y", nan, ref, Precision::Float).pass);
    CHECK(compare("y", nan, ref, Precision::Float).note == "non-finite value in our result");
    // A NaN in the reference is blamed on the fixture file, not on our result.
    const Row bad_ref = compare("y", ref, nan, Precision::Float);
    CHECK(!bad_ref.pass);
    CHECK(bad_ref.note == "the reference itself has a NaN (element 1): a bad fixture file");
    Tensor<double> off = ref.clone();
    off[0] += 6.0 * 5e-9;  // error 5e-9
    CHECK(!compare("y", off, ref, Precision::Double).pass);
    CHECK(compare("y", off, ref, Precision::Float).pass);
    CHECK(compare("y", off, ref, Precision::Float).error == doctest::Approx(5e-9).epsilon(1e-6));
    off[0] = ref[0] + 6.0 * 2e-4;  // error 2e-4
    CHECK(!compare("y", off, ref, Precision::Float).pass);
    // An all-zero reference: the scale floor 1e-30 makes any difference a failure.
    Tensor<double> zero(Shape{2});
    Tensor<double> tiny = Tensor<double>::full(Shape{2}, 1e-20);
    CHECK(compare("z", zero, zero, Precision::Double).pass);
    CHECK(!compare("z", tiny, zero, Precision::Float).pass);
}

TEST_CASE("fixtures: an unreadable case file is a FAIL row naming the problem") {
    TempDir dir;
    std::ofstream(dir.file("broken.safetensors"), std::ios::binary) << "abc";
    const Result r = run({dir.path.string(), "--dtype", "float"});
    CHECK(r.code == 1);
    CHECK(r.out.find("cannot read the case") != std::string::npos);
    CHECK(r.out.find("shorter than the 8-byte") != std::string::npos);
}
}  // namespace test_fixtures_tool
