// Tensor, tape and GEMM basics. Expected numbers are worked by hand or come from gemm_ref.
#include <doctest/doctest.h>

#include <sparsepose/core/gemm.hpp>
#include <sparsepose/core/ops.hpp>
#include <sparsepose/core/parallel.hpp>
#include <sparsepose/core/rng.hpp>
#include <sparsepose/core/tape.hpp>
#include <sparsepose/core/tensor.hpp>
#include "test_util.hpp"

namespace test_core {
using namespace sparsepose_test;

using namespace sparsepose;


TEST_CASE("Tensor: shape, aligned storage, views, reshape") {
    Tensor<float> t(Shape{2, 3, 22, 3, 3});
    CHECK(t.rank() == 5);
    CHECK(t.numel() == 2 * 3 * 22 * 9);
    CHECK(reinterpret_cast<uintptr_t>(t.data()) % kTensorAlignment == 0);
    CHECK(t.array().sum() == 0.0f);
    t.at({1, 2, 21, 2, 2}) = 5.0f;
    CHECK(t[t.numel() - 1] == 5.0f);
    Tensor<float> r = t.reshape(Shape{6, 198});
    CHECK(r.data() == t.data());
    CHECK(r.matrix().rows() == 6);
    Tensor<float> c = t.clone();
    CHECK(c.data() != t.data());
    CHECK(c[c.numel() - 1] == 5.0f);
    CHECK(Shape{1, 2, 3, 4, 5, 6}.rank() == 6);
    CHECK(error_of([] { Shape s{1, 2, 3, 4, 5, 6, 7}; }).find("more than 6") != std::string::npos);
    CHECK(error_of([&] { t.reshape(Shape{5}); }).find("reshape") != std::string::npos);
    CHECK(error_of([&] { t.at({0, 0, 22, 0, 0}); }).find("out of range") != std::string::npos);
}

TEST_CASE("shape errors name the op and both shapes") {
    auto a = Var<double>::leaf(Tensor<double>(Shape{2, 3}));
    auto b = Var<double>::leaf(Tensor<double>(Shape{4, 5}));
    std::string e = error_of([&] { matmul(a, b); });
    CHECK(e.find("matmul") != std::string::npos);
    CHECK(e.find("[2, 3]") != std::string::npos);
    CHECK(e.find("[4, 5]") != std::string::npos);
    e = error_of([&] { add(a, b); });
    CHECK(e.find("add") != std::string::npos);
    CHECK(e.find("[4, 5]") != std::string::npos);
}

TEST_CASE("tape: backward accumulates, frees, and refuses a freed tape") {
    Tape<double>::active().clear();
    auto x = Var<double>::leaf(Tensor<double>::from(Shape{3}, {1, 2, 3}));
    auto y = sum_all(mul(x, x));  // d/dx = 2x
    CHECK(Tape<double>::active().size() == 2);
    backward(y, /*retain_graph=*/true);
    CHECK(x.grad()[2] == doctest::Approx(6.0));
    backward(y);  // second call on a retained tape: gradients accumulate
    CHECK(x.grad()[2] == doctest::Approx(12.0));
    CHECK(Tape<double>::active().size() == 0);
    std::string e = error_of([&] { backward(y); });
    CHECK(e.find("freed") != std::string::npos);
    CHECK(e.find("sum_all") != std::string::npos);
    x.zero_grad();
    CHECK(x.grad()[2] == 0.0);
}

TEST_CASE("no-grad scope records and saves nothing") {
    Tape<float>::active().clear();
    auto x = Var<float>::leaf(Tensor<float>::full(Shape{4, 4}, 1.0f));
    {
        NoGradGuard guard;
        auto y = matmul(x, x);
        CHECK_FALSE(y.requires_grad());
        CHECK(y.value()[0] == doctest::Approx(4.0f));
    }
    CHECK(Tape<float>::active().size() == 0);
    auto z = matmul(x, x);
    CHECK(z.requires_grad());
    CHECK(Tape<float>::active().size() == 1);
    std::string e = error_of([&] { backward(z); });
    CHECK(e.find("upstream") != std::string::npos);
    Tape<float>::active().clear();
    auto c = Var<float>::constant(Tensor<float>(Shape{2}));
    CHECK(error_of([&] { backward(sum_all(c)); }).find("does not require") != std::string::npos);
}

TEST_CASE("gemm matches the reference loop for every transpose, with strides and beta") {
    Rng rng(11);
    for (bool ta : {false, true})
        for (bool tb : {false, true}) {
            const int64_t M = 37, N = 53, K = 29;
            const int64_t lda = (ta ? M : K) + 3, ldb = (tb ? K : N) + 2, ldc = N + 1;
            std::vector<double> A(static_cast<size_t>((ta ? K : M) * lda)), B(static_cast<size_t>((tb ? N : K) * ldb));
            std::vector<double> C(static_cast<size_t>(M * ldc)), R;
            for (auto& v : A) v = rng.uniform(-1, 1);
            for (auto& v : B) v = rng.uniform(-1, 1);
            for (auto& v : C) v = rng.uniform(-1, 1);
            R = C;
            gemm<double>(ta, tb, M, N, K, 0.5, A.data(), lda, B.data(), ldb, 2.0, C.data(), ldc);
            gemm_ref<double>(ta, tb, M, N, K, 0.5, A.data(), lda, B.data(), ldb, 2.0, R.data(), ldc);
            double worst = 0;
            for (size_t i = 0; i < C.size(); ++i) worst = std::max(worst, std::fabs(C[i] - R[i]));
            CHECK(worst < 1e-12);
        }
}

TEST_CASE("Rng is deterministic and its state round-trips") {
    Rng a(42), b(42);
    for (int i = 0; i < 5; ++i) CHECK(a.next_u64() == b.next_u64());
    Rng::State s = a.state();
    double x = a.normal();
    a.set_state(s);
    CHECK(a.normal() == x);
    double m = 0;
    Rng c(7);
    for (int i = 0; i < 20000; ++i) m += c.normal();
    CHECK(std::fabs(m / 20000) < 0.03);
}

TEST_CASE("thread count is settable") {
    set_num_threads(1);
    CHECK(num_threads() == 1);
    set_num_threads(2);
    CHECK(num_threads() == (openmp_enabled() ? 2 : 1));
}
}  // namespace test_core
