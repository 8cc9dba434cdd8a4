// The three 6D layouts against PyTorch: tests/data/fixtures/torch/rot6d_{columns,rows,interleaved}.safetensors
// (PyTorch reference cases made by make_torch_fixtures.py with torch 1.13 in float64). Each file
// holds input.x [2, 5, 6], output.y [2, 5, 3, 3], upstream.y and grad.input.x = d sum(y * upstream) / dx;
// its `call` metadata defines the layout. Checked in double and float, forward and gradient.
#include <doctest/doctest.h>

#include <cstdlib>
#include <filesystem>
#include <sparsepose/body/rotation_ops.hpp>
#include <sparsepose/core/ops.hpp>
#include <sparsepose/io/safetensors.hpp>
#include "test_util.hpp"

namespace test_body_rot6d_fixtures {
using namespace sparsepose_test;

using namespace sparsepose;
using namespace sparsepose::body;
namespace fs = std::filesystem;

namespace {
fs::path fixture(const std::string& name) {
    return test_data_dir() / "fixtures" / "torch" / (name + ".safetensors");
}

double max_rel(const Tensor<double>& a, const Tensor<double>& b) {
    REQUIRE(a.shape() == b.shape());
    double d = 0, s = 0;
    for (int64_t i = 0; i < a.numel(); ++i) {
        d = std::max(d, std::fabs(a[i] - b[i]));
        s = std::max(s, std::fabs(b[i]));
    }
    return d / std::max(s, 1e-300);
}

template <class T>
void check_layout(const std::string& name, Rot6dLayout layout, double tol) {
    io::SafetensorsFile f = io::SafetensorsFile::open(fixture(name).string());
    CHECK(f.metadata("module") == "rotation_6d");
    Var<T> x = Var<T>::leaf(f.tensor<T>("input.x"));
    Var<T> y = rot6d_to_matrix(x, layout);
    Var<T> up = Var<T>::constant(f.tensor<T>("upstream.y"));
    backward(sum_all(mul(y, up)));
    const double ey = max_rel(y.value().template cast<double>(), f.tensor<double>("output.y"));
    const double eg = max_rel(x.grad().template cast<double>(), f.tensor<double>("grad.input.x"));
    MESSAGE(name << " (" << (sizeof(T) == 8 ? std::string("double") : std::string("float")) << "): output rel error " << ey
                 << ", gradient rel error " << eg);
    CHECK(ey < tol);
    CHECK(eg < tol);
    // A wrong layout must not pass (the fixtures really distinguish them).
    Rot6dLayout other = layout == Rot6dLayout::columns ? Rot6dLayout::rows : Rot6dLayout::columns;
    Var<T> wrong = rot6d_to_matrix(Var<T>::constant(f.tensor<T>("input.x")), other);
    CHECK(max_rel(wrong.value().template cast<double>(), f.tensor<double>("output.y")) > 1e-2);
}
}  // namespace

TEST_CASE("rot6d_to_matrix matches PyTorch in all three layouts (forward and gradient)") {
    const std::pair<const char*, Rot6dLayout> cases[] = {
        {"rot6d_columns", Rot6dLayout::columns}, {"rot6d_rows", Rot6dLayout::rows}, {"rot6d_interleaved", Rot6dLayout::interleaved}};
    for (const auto& c : cases) {
        const std::string name = c.first;  // not a structured binding: doctest's macros capture it
        const Rot6dLayout layout = c.second;
        REQUIRE_MESSAGE(fs::exists(fixture(name)), fixture(name).string());
        check_layout<double>(name, layout, 1e-12);
        check_layout<float>(name, layout, 1e-5);
    }
}
}  // namespace test_body_rot6d_fixtures
