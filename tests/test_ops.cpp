// Forward values, error paths, views, dropout, initialisers and float/double agreement of the core ops
// (unary, activation, softmax, layer_norm, shape, index, dropout, distance; init.hpp). Gradients
// themselves are checked numerically by the gradient-check table (tests/test_gradcheck_table.cpp).
// Where the expected numbers come from is said at each check: hand derivation, a closed form evaluated
// with Python's math module (quoted to 16 digits), or PyTorch fixtures (tests/data/fixtures/torch).
#include <doctest/doctest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <limits>
#include <sparsepose/core/gradcheck.hpp>
#include <sparsepose/core/init.hpp>
#include <sparsepose/core/ops.hpp>
#include <sparsepose/core/rng.hpp>
#include <sparsepose/core/tape.hpp>
#include <string>
#include <utility>
#include <vector>

#include <sparsepose/testing/fixtures_functional.hpp>
#include "fixture_cases.hpp"
#include "test_util.hpp"

namespace test_ops {
using namespace sparsepose_test;

using namespace sparsepose;

namespace {
bool contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

Var<double> leaf(Shape s, std::vector<double> v) { return Var<double>::leaf(Tensor<double>::from(s, std::move(v))); }

// d/dx of <f(x), r> for a one-input op, via backward.
template <class F>
Tensor<double> vjp(F f, const Var<double>& x, const Tensor<double>& r) {
    x.node()->grad = Tensor<double>();
    Var<double> y = f(x);
    backward(y, r);
    return x.grad();
}
}  // namespace

TEST_CASE("unary math: hand values and domain errors") {
    auto x = leaf({4}, {-2.0, -0.5, 0.0, 3.0});
    auto check = [](const Var<double>& y, std::vector<double> want) {
        REQUIRE(y.numel() == static_cast<int64_t>(want.size()));
        for (size_t i = 0; i < want.size(); ++i) CHECK(y.value()[static_cast<int64_t>(i)] == doctest::Approx(want[i]).epsilon(1e-15));
    };
    check(neg(x), {2.0, 0.5, 0.0, -3.0});
    check(scale(x, 2.0), {-4.0, -1.0, 0.0, 6.0});
    check(abs(x), {2.0, 0.5, 0.0, 3.0});
    check(pow(x, 3.0), {-8.0, -0.125, 0.0, 27.0});
    check(pow(x, 2.0), {4.0, 0.25, 0.0, 9.0});
    check(pow(x, 0.0), {1.0, 1.0, 1.0, 1.0});
    auto p = leaf({3}, {1.0, 4.0, 0.25});
    check(sqrt(p), {1.0, 2.0, 0.5});
    check(log(p), {0.0, 2 * std::log(2.0), -2 * std::log(2.0)});
    check(pow(p, -0.5), {1.0, 0.5, 2.0});
    check(exp(leaf({2}, {0.0, 1.0})), {1.0, 2.718281828459045});

    // abs' subgradient at 0 is 0 (PyTorch), relu' at 0 is 0.
    Tensor<double> g = vjp([](const Var<double>& v) { return abs(v); }, x, Tensor<double>::full(Shape{4}, 1.0));
    CHECK(g[0] == -1.0);
    CHECK(g[2] == 0.0);
    CHECK(g[3] == 1.0);

    std::string e = error_of([&] { log(x); });
    CHECK(contains(e, "log"));
    CHECK(contains(e, "[4]"));
    CHECK(contains(e, "x[0] = -2"));
    CHECK(contains(error_of([&] { log(leaf({2}, {1.0, 0.0})); }), "x[1] = 0"));
    CHECK(contains(error_of([&] { sqrt(x); }), "sqrt"));
    CHECK(contains(error_of([&] { pow(x, 0.5); }), "non-integer exponent"));
    CHECK(contains(error_of([&] { pow(x, -1.0); }), "negative exponent"));
    CHECK(contains(error_of([&] { pow(x, std::numeric_limits<double>::infinity()); }), "pow"));
}

TEST_CASE("activations: closed forms and saturation without NaN") {
    // gelu = x Phi(x), gelu_tanh = PyTorch's tanh form; values from Python math.erf / math.tanh.
    auto x = leaf({4}, {1.0, -1.0, 2.5, -3.0});
    const double ge[] = {0.8413447460685429, -0.15865525393145707, 2.4844758366855597, -0.00404969409489031};
    const double gt[] = {0.8411919906082768, -0.15880800939172324, 2.484915733910001, -0.0036373920817729943};
    Var<double> y1 = gelu(x), y2 = gelu_tanh(x);
    for (int i = 0; i < 4; ++i) {
        CHECK(y1.value()[i] == doctest::Approx(ge[i]).epsilon(1e-14));
        CHECK(y2.value()[i] == doctest::Approx(gt[i]).epsilon(1e-14));
    }
    auto big = leaf({4}, {-1000.0, -40.0, 40.0, 1000.0});
    Var<double> s = sigmoid(big);
    CHECK(s.value()[0] == 0.0);
    CHECK(s.value()[3] == 1.0);
    CHECK(s.value()[1] > 0.0);  // exp(-40) is representable
    Var<double> t = tanh(big);
    CHECK(t.value()[0] == -1.0);
    CHECK(t.value()[3] == 1.0);
    CHECK(sigmoid(leaf({1}, {0.0})).value()[0] == 0.5);
    Var<double> r = relu(leaf({3}, {-1.0, 0.0, 2.0}));
    CHECK(r.value()[0] == 0.0);
    CHECK(r.value()[1] == 0.0);
    CHECK(r.value()[2] == 2.0);
    Tensor<double> gs = vjp([](const Var<double>& v) { return sigmoid(v); }, big, Tensor<double>::full(Shape{4}, 1.0));
    for (int i = 0; i < 4; ++i) CHECK(std::isfinite(gs[i]));
    CHECK(gs[0] == 0.0);
}

TEST_CASE("softmax / log_softmax: values, stability, masks, errors") {
    // softmax([1, 2, 3]) from Python math.exp.
    auto x = leaf({2, 3}, {1.0, 2.0, 3.0, 1001.0, 1002.0, 1003.0});
    Var<double> y = softmax(x);
    const double want[] = {0.09003057317038046, 0.24472847105479767, 0.6652409557748219};
    for (int r = 0; r < 2; ++r)
        for (int j = 0; j < 3; ++j) CHECK(y.value().at({r, j}) == doctest::Approx(want[j]).epsilon(1e-14));
    Var<double> ly = log_softmax(x);
    for (int r = 0; r < 2; ++r)
        for (int j = 0; j < 3; ++j) CHECK(ly.value().at({r, j}) == doctest::Approx(std::log(want[j])).epsilon(1e-14));

    const double inf = std::numeric_limits<double>::infinity();
    Var<double> m = softmax(leaf({1, 3}, {0.0, -inf, 0.0}));
    CHECK(m.value()[0] == 0.5);
    CHECK(m.value()[1] == 0.0);
    CHECK(log_softmax(leaf({1, 3}, {0.0, -inf, 0.0})).value()[1] == -inf);

    std::string e = error_of([&] { softmax(leaf({2, 2}, {0.0, 1.0, -inf, -inf})); });
    CHECK(contains(e, "softmax"));
    CHECK(contains(e, "row 1"));
    CHECK(contains(e, "[2, 2]"));
    CHECK(contains(error_of([&] { log_softmax(leaf({2}, {0.0, std::nan("")})); }), "log_softmax"));
    CHECK(contains(error_of([&] { softmax(leaf({1}, {inf})); }), "non-finite"));
    CHECK(contains(error_of([&] { softmax(Var<double>::leaf(Tensor<double>::scalar(1.0))); }), "scalar"));
}

TEST_CASE("layer_norm: hand values (biased variance), affine, errors") {
    // Row [1, 2, 3, 4]: mean 2.5, biased var 1.25; rstd = 1 / sqrt(1.25 + 1e-5) = 0.894423613312618.
    auto x = leaf({2, 4}, {1, 2, 3, 4, 10, 10, 10, 10});
    Var<double> y = layer_norm(x, 1e-5);
    const double rs = 0.894423613312618;
    for (int j = 0; j < 4; ++j) CHECK(y.value().at({0, j}) == doctest::Approx((j + 1 - 2.5) * rs).epsilon(1e-13));
    for (int j = 0; j < 4; ++j) CHECK(y.value().at({1, j}) == 0.0);  // constant row -> 0, no NaN
    auto w = leaf({4}, {1, 2, 3, 4});
    auto b = leaf({4}, {0.5, 0.5, 0.5, 0.5});
    Var<double> ya = layer_norm(x, w, b, 1e-5);
    for (int j = 0; j < 4; ++j)
        CHECK(ya.value().at({0, j}) == doctest::Approx((j + 1 - 2.5) * rs * (j + 1) + 0.5).epsilon(1e-13));
    CHECK(ya.value().at({1, 2}) == 0.5);
    // The constant row's input gradient is rstd * (g - mean g) (xhat = 0): with g = w it is
    // 1/sqrt(1e-5) * (w - 2.5) (hand derivation).
    Tensor<double> up = Tensor<double>::full(Shape{2, 4}, 1.0);
    backward(ya, up);
    for (int j = 0; j < 4; ++j)
        CHECK(x.grad().at({1, j}) == doctest::Approx((j + 1 - 2.5) / std::sqrt(1e-5)).epsilon(1e-10));
    // d bias = sum of g over rows = 2; d weight = sum of g * xhat.
    for (int j = 0; j < 4; ++j) CHECK(b.grad()[j] == 2.0);
    CHECK(w.grad()[0] == doctest::Approx(-1.5 * rs).epsilon(1e-13));

    std::string e = error_of([&] { layer_norm(x, leaf({3}, {1, 1, 1}), b); });
    CHECK(contains(e, "layer_norm"));
    CHECK(contains(e, "[3]"));
    CHECK(contains(e, "[2, 4]"));
    CHECK(contains(error_of([&] { layer_norm(x, w, leaf({2, 2}, {1, 1, 1, 1})); }), "bias"));
    CHECK(contains(error_of([&] { layer_norm(x, 0.0); }), "eps"));
    CHECK(contains(error_of([&] { layer_norm(Var<double>::leaf(Tensor<double>(Shape{3, 0}))); }), "empty"));
}

TEST_CASE("reshape is a view and its backward only reshapes the gradient") {
    auto x = leaf({2, 3}, {1, 2, 3, 4, 5, 6});
    Var<double> v = reshape(x, Shape{3, 2});
    CHECK(v.value().data() == x.value().data());  // shares the buffer
    CHECK(v.shape() == Shape{3, 2});
    Tensor<double> up = Tensor<double>::from(Shape{3, 2}, {10, 20, 30, 40, 50, 60});
    x.node()->grad = Tensor<double>::full(Shape{2, 3}, 1.0);  // accumulation, not assignment
    backward(v, up);
    for (int i = 0; i < 6; ++i) CHECK(x.grad()[i] == 10.0 * (i + 1) + 1.0);
    CHECK(x.grad().shape() == Shape{2, 3});
    std::string e = error_of([&] { reshape(x, Shape{4}); });
    CHECK(contains(e, "reshape"));
    CHECK(contains(e, "[2, 3]"));
    CHECK(contains(e, "[4]"));
}

TEST_CASE("permute / transpose / slice / concat / stack: values and errors") {
    // x[i, j, k] = 100 i + 10 j + k, shape [2, 3, 4].
    std::vector<double> v;
    for (int i = 0; i < 2; ++i)
        for (int j = 0; j < 3; ++j)
            for (int k = 0; k < 4; ++k) v.push_back(100 * i + 10 * j + k);
    auto x = leaf({2, 3, 4}, v);
    Var<double> p = permute(x, {2, 0, 1});
    CHECK(p.shape() == Shape{4, 2, 3});
    for (int k = 0; k < 4; ++k)
        for (int i = 0; i < 2; ++i)
            for (int j = 0; j < 3; ++j) CHECK(p.value().at({k, i, j}) == 100 * i + 10 * j + k);
    Var<double> t = transpose(x, 0, -1);
    CHECK(t.shape() == Shape{4, 3, 2});
    CHECK(t.value().at({3, 1, 1}) == 113);
    CHECK(permute(x, {-1, 0, 1}).value().at({2, 1, 0}) == 102);
    std::string e = error_of([&] { permute(x, {0, 0, 1}); });
    CHECK(contains(e, "permute"));
    CHECK(contains(e, "[2, 3, 4]"));
    CHECK(contains(error_of([&] { permute(x, {0, 1}); }), "not a permutation"));
    CHECK(contains(error_of([&] { transpose(x, 0, 3); }), "transpose"));

    Var<double> s = slice(x, 1, 1, 3);
    CHECK(s.shape() == Shape{2, 2, 4});
    CHECK(s.value().at({1, 0, 2}) == 112);
    CHECK(slice(x, -1, -2, 4).value().at({0, 2, 0}) == 22);
    CHECK(slice(x, 0, 1, 1).numel() == 0);
    e = error_of([&] { slice(x, 1, 2, 5); });
    CHECK(contains(e, "slice"));
    CHECK(contains(e, "[2, 5)"));
    CHECK(contains(e, "size 3"));
    CHECK(contains(e, "[2, 3, 4]"));
    CHECK(contains(error_of([&] { slice(x, 1, 2, 1); }), "out of range"));
    CHECK(contains(error_of([&] { slice(x, 3, 0, 1); }), "axis 3"));
    CHECK(contains(error_of([&] { slice(x, 0, -3, 1); }), "out of range"));

    auto a = leaf({2, 1}, {1, 2});
    auto b = leaf({2, 2}, {3, 4, 5, 6});
    Var<double> c = concat<double>({a, b}, 1);
    CHECK(c.shape() == Shape{2, 3});
    const double cw[] = {1, 3, 4, 2, 5, 6};
    for (int i = 0; i < 6; ++i) CHECK(c.value()[i] == cw[i]);
    e = error_of([&] { concat<double>({a, b}, 0); });
    CHECK(contains(e, "concat"));
    CHECK(contains(e, "[2, 2]"));
    CHECK(contains(e, "[2, 1]"));
    CHECK(contains(error_of([&] { concat<double>({}, 0); }), "at least one"));

    auto u = leaf({2}, {1, 2});
    auto w = leaf({2}, {3, 4});
    Var<double> st0 = stack<double>({u, w}, 0), st1 = stack<double>({u, w}, -1);
    CHECK(st0.shape() == Shape{2, 2});
    CHECK(st0.value()[1] == 2);
    CHECK(st1.value()[1] == 3);
    CHECK(contains(error_of([&] { stack<double>({u, b}, 0); }), "stack"));
    CHECK(contains(error_of([&] { stack<double>({u, w}, 2); }), "axis 2"));
    // Backward of concat reaches each input's own slice.
    backward(sum_all(mul(c, Var<double>::constant(Tensor<double>::from(Shape{2, 3}, {1, 2, 3, 4, 5, 6})))));
    CHECK(a.grad()[0] == 1);
    CHECK(a.grad()[1] == 4);
    CHECK(b.grad()[3] == 6);
}

TEST_CASE("index_select / gather: values, repeated indices, errors") {
    auto x = leaf({3, 2}, {1, 2, 3, 4, 5, 6});
    Var<double> s = index_select(x, 0, {2, 0, 2});
    CHECK(s.shape() == Shape{3, 2});
    const double sw[] = {5, 6, 1, 2, 5, 6};
    for (int i = 0; i < 6; ++i) CHECK(s.value()[i] == sw[i]);
    backward(sum_all(s));
    // Row 2 was picked twice: its gradient is 2 (the backward sums repeats), row 1 never: 0.
    CHECK(x.grad().at({2, 0}) == 2);
    CHECK(x.grad().at({1, 1}) == 0);
    CHECK(x.grad().at({0, 1}) == 1);
    std::string e = error_of([&] { index_select(x, 0, {0, 3}); });
    CHECK(contains(e, "index_select"));
    CHECK(contains(e, "index 3"));
    CHECK(contains(e, "[3, 2]"));
    CHECK(contains(error_of([&] { index_select(x, 1, {-1}); }), "out of range"));

    // torch.gather(x, 1, [[1, 1], [0, 1], [1, 0]]) = [[2, 2], [3, 4], [6, 5]] (by hand).
    auto y = leaf({3, 2}, {1, 2, 3, 4, 5, 6});
    IndexTensor idx(Shape{3, 2}, {1, 1, 0, 1, 1, 0});
    Var<double> g = gather(y, 1, idx);
    const double gw[] = {2, 2, 3, 4, 6, 5};
    for (int i = 0; i < 6; ++i) CHECK(g.value()[i] == gw[i]);
    backward(sum_all(g));
    CHECK(y.grad().at({0, 0}) == 0);
    CHECK(y.grad().at({0, 1}) == 2);
    // dim 0 with a smaller index: gather(x, 0, [[2, 0]]) = [[5, 2]].
    Var<double> g0 = gather(y, 0, IndexTensor(Shape{1, 2}, {2, 0}));
    CHECK(g0.value()[0] == 5);
    CHECK(g0.value()[1] == 2);
    e = error_of([&] { gather(y, 1, IndexTensor(Shape{3, 2}, {1, 1, 0, 2, 1, 0})); });
    CHECK(contains(e, "gather"));
    CHECK(contains(e, "index 2 at [1, 1]"));
    CHECK(contains(e, "[3, 2]"));
    CHECK(contains(error_of([&] { gather(y, 1, IndexTensor(Shape{4, 1}, {0, 0, 0, 0})); }), "no larger size"));
    CHECK(contains(error_of([&] { gather(y, 1, IndexTensor(Shape{6}, {0, 0, 0, 0, 0, 0})); }), "rank"));
    CHECK(contains(error_of([] { IndexTensor(Shape{2}, {0}); }), "IndexTensor"));
}

TEST_CASE("dropout: deterministic for a seed, inverted scaling, eval identity") {
    const int64_t n = 100000;
    auto x = Var<double>::leaf(Tensor<double>::full(Shape{n}, 2.0));
    Rng r1(7), r2(7), r3(8);
    Var<double> a = dropout(x, 0.25, true, r1);
    Var<double> b = dropout(x, 0.25, true, r2);
    Var<double> c = dropout(x, 0.25, true, r3);
    int64_t dropped = 0, differ = 0, bad_value = 0, not_repeated = 0;
    const double kept = 2.0 / 0.75;
    for (int64_t i = 0; i < n; ++i) {
        const double v = a.value()[i];
        bad_value += !(v == 0.0 || std::fabs(v - kept) <= 1e-15 * kept);
        dropped += v == 0.0;
        not_repeated += v != b.value()[i];
        differ += v != c.value()[i];
    }
    CHECK(bad_value == 0);     // every element is 0 or x / (1 - p)
    CHECK(not_repeated == 0);  // same seed, same mask
    // Binomial(n, 0.25): std = sqrt(n p (1 - p)) ~ 137; allow 5 std.
    CHECK(std::llabs(dropped - n / 4) < 685);
    CHECK(differ > n / 10);
    // The mean is preserved in expectation: |mean - 2| within 5 std of the per-element spread / sqrt(n).
    const double mean = a.value().array().mean();
    CHECK(std::fabs(mean - 2.0) < 5 * 2.0 * std::sqrt(0.25 / 0.75) / std::sqrt(double(n)));
    // Backward multiplies by the same mask.
    Tensor<double> up = Tensor<double>::full(Shape{n}, 1.0);
    backward(a, up);
    for (int64_t i = 0; i < n; i += 997) CHECK(x.grad()[i] == a.value()[i] / 2.0);

    Rng r4(7);
    const auto before = r4.state().words;
    CHECK(dropout(x, 0.25, false, r4).node() == x.node());
    CHECK(dropout(x, 0.0, true, r4).node() == x.node());
    CHECK(r4.state().words == before);  // eval does not consume random numbers
    Var<double> all = dropout(x, 1.0, true, r4);
    CHECK(all.value().array().abs().maxCoeff() == 0.0);
    std::string e = error_of([&] { dropout(x, 1.5, true, r4); });
    CHECK(contains(e, "dropout"));
    CHECK(contains(e, "1.5"));
    CHECK(contains(error_of([&] { dropout(x, -0.1, true, r4); }), "[0, 1]"));
    // The documented rule (core/ops/dropout.hpp): element i is dropped exactly when the i-th uniform() of
    // the generator is < p; replayed here from a generator in the same state, for a p that is not a
    // power of two.
    Rng r5(21), replay(21);
    Var<double> d = dropout(x, 0.3, true, r5);
    int64_t mismatched = 0;
    for (int64_t i = 0; i < n; ++i) mismatched += (replay.uniform() < 0.3) != (d.value()[i] == 0.0);
    CHECK(mismatched == 0);
}

TEST_CASE("distances: cosine, l2 norm (safe at 0), squared error, mse") {
    auto a = leaf({4, 2}, {1, 0, 1, 2, 1, 0, 0, 0});
    auto b = leaf({4, 2}, {0, 1, 2, 4, -1, 0, 1, 1});
    Var<double> c = cosine_similarity(a, b);
    CHECK(c.shape() == Shape{4});
    CHECK(c.value()[0] == 0.0);
    CHECK(c.value()[1] == doctest::Approx(1.0).epsilon(1e-15));
    CHECK(c.value()[2] == -1.0);
    CHECK(c.value()[3] == 0.0);  // zero vector: clamped at eps, no NaN
    backward(sum_all(c));
    // Clamped row: d cos / d a = b / eps (hand derivation) = 1e8.
    CHECK(a.grad().at({3, 0}) == doctest::Approx(1e8).epsilon(1e-12));
    CHECK(b.grad().at({3, 0}) == 0.0);
    for (int i = 0; i < 8; ++i) CHECK(std::isfinite(a.grad()[i]));
    std::string e = error_of([&] { cosine_similarity(a, leaf({2, 2}, {1, 1, 1, 1})); });
    CHECK(contains(e, "cosine_similarity"));
    CHECK(contains(e, "[4, 2]"));
    CHECK(contains(e, "[2, 2]"));

    auto x = leaf({2, 2}, {3, 4, 0, 0});
    Var<double> n = l2_norm_rows(x);
    CHECK(n.value()[0] == 5.0);
    CHECK(n.value()[1] == 0.0);
    backward(sum_all(n));
    CHECK(x.grad()[0] == doctest::Approx(0.6).epsilon(1e-15));
    CHECK(x.grad()[1] == doctest::Approx(0.8).epsilon(1e-15));
    CHECK(x.grad()[2] == 0.0);  // zero row: gradient 0, not NaN
    CHECK(x.grad()[3] == 0.0);

    auto p = leaf({3}, {1, 2, 3});
    auto q = leaf({3}, {1, 0, 6});
    Var<double> se = squared_error(p, q);
    CHECK(se.value()[1] == 4.0);
    CHECK(se.value()[2] == 9.0);
    Var<double> m = mse(p, q);
    CHECK(m.shape().numel() == 1);
    CHECK(m.value()[0] == doctest::Approx(13.0 / 3.0).epsilon(1e-15));
    backward(m);
    CHECK(p.grad()[2] == doctest::Approx(2.0 * -3.0 / 3.0).epsilon(1e-15));
    CHECK(q.grad()[2] == doctest::Approx(2.0).epsilon(1e-15));
    CHECK(contains(error_of([&] { mse(p, leaf({2}, {1, 2})); }), "mse"));
    CHECK(contains(error_of([&] { squared_error(p, leaf({1, 3}, {1, 2, 3})); }), "squared_error"));
}

namespace {
struct Stats {
    double mean = 0, std = 0, lo = 1e300, hi = -1e300;
};
template <class T>
Stats stats(const Tensor<T>& t) {
    Stats s;
    for (int64_t i = 0; i < t.numel(); ++i) {
        s.mean += t[i];
        s.lo = std::min<double>(s.lo, t[i]);
        s.hi = std::max<double>(s.hi, t[i]);
    }
    s.mean /= double(t.numel());
    for (int64_t i = 0; i < t.numel(); ++i) s.std += (t[i] - s.mean) * (t[i] - s.mean);
    s.std = std::sqrt(s.std / double(t.numel()));
    return s;
}
}  // namespace

TEST_CASE("init: bounds, mean and std match the formulas (PyTorch's fans)") {
    Rng rng(11);
    // 256 x 400 = 102400 draws: the sample std of a mean is std / 320, checked to 5 of those.
    Tensor<float> w(Shape{256, 400});
    init::uniform(w, rng, -0.5, 1.5);
    Stats s = stats(w);
    CHECK(s.lo >= -0.5);
    CHECK(s.hi < 1.5);
    CHECK(std::fabs(s.mean - 0.5) < 5 * (2 / std::sqrt(12.0)) / 320);
    CHECK(s.std == doctest::Approx(2 / std::sqrt(12.0)).epsilon(0.01));

    init::normal(w, rng, 1.0, 0.2);
    s = stats(w);
    CHECK(std::fabs(s.mean - 1.0) < 5 * 0.2 / 320);
    CHECK(s.std == doctest::Approx(0.2).epsilon(0.01));

    // xavier_uniform on [256, 400]: bound sqrt(6 / 656).
    const double xb = std::sqrt(6.0 / 656.0);
    init::xavier_uniform(w, rng);
    s = stats(w);
    CHECK(s.hi <= xb);
    CHECK(s.lo >= -xb);
    CHECK(s.hi > 0.99 * xb);
    CHECK(s.std == doctest::Approx(xb / std::sqrt(3.0)).epsilon(0.01));
    init::xavier_normal(w, rng, 2.0);
    CHECK(stats(w).std == doctest::Approx(2.0 * std::sqrt(2.0 / 656.0)).epsilon(0.01));

    // kaiming: std = sqrt(2) / sqrt(fan); fan_in 400, fan_out 256.
    init::kaiming_normal(w, rng);
    CHECK(stats(w).std == doctest::Approx(std::sqrt(2.0 / 400.0)).epsilon(0.01));
    init::kaiming_normal(w, rng, 0.0, init::FanMode::fan_out);
    CHECK(stats(w).std == doctest::Approx(std::sqrt(2.0 / 256.0)).epsilon(0.01));
    init::kaiming_uniform(w, rng);
    s = stats(w);
    CHECK(s.hi <= std::sqrt(6.0 / 400.0));
    CHECK(s.hi > 0.99 * std::sqrt(6.0 / 400.0));

    // nn.Linear default: weight and bias in U(-1/sqrt(I), 1/sqrt(I)).
    Tensor<double> lw(Shape{64, 100}), lb(Shape{64});
    init::linear_default(lw, lb, rng);
    s = stats(lw);
    CHECK(s.hi <= 0.1);
    CHECK(s.lo >= -0.1);
    CHECK(s.hi > 0.099);
    CHECK(s.std == doctest::Approx(0.1 / std::sqrt(3.0)).epsilon(0.03));
    s = stats(lb);
    CHECK(s.hi <= 0.1);
    CHECK(s.lo >= -0.1);
    CHECK(s.hi - s.lo > 0.1);
    Tensor<double> nob;
    init::linear_default(lw, nob, rng);  // a Linear without bias

    // Fans of a conv-shaped weight [8, 4, 3]: fan_in 12, fan_out 24 (torch.nn.init rule).
    init::Fans f = init::fans(Shape{8, 4, 3});
    CHECK(f.fan_in == 12);
    CHECK(f.fan_out == 24);
    CHECK(init::calculate_gain("tanh") == doctest::Approx(5.0 / 3.0));
    CHECK(init::calculate_gain("leaky_relu", std::sqrt(5.0)) == doctest::Approx(std::sqrt(1.0 / 3.0)));

    // Same seed, same tensor.
    Tensor<float> t1(Shape{5, 7}), t2(Shape{5, 7});
    Rng ra(3), rb(3);
    init::kaiming_uniform(t1, ra);
    init::kaiming_uniform(t2, rb);
    for (int64_t i = 0; i < t1.numel(); ++i) CHECK(t1[i] == t2[i]);

    Tensor<double> v1(Shape{5});
    std::string e = error_of([&] { init::xavier_uniform(v1, rng); });
    CHECK(contains(e, "xavier_uniform"));
    CHECK(contains(e, "[5]"));
    CHECK(contains(error_of([&] { init::uniform(v1, rng, 1.0, 0.0); }), "init::uniform"));
    CHECK(contains(error_of([&] { init::normal(v1, rng, 0.0, -1.0); }), "init::normal"));
    CHECK(contains(error_of([&] { init::linear_default(lw, v1, rng); }), "bias must be [64]"));
    CHECK(contains(error_of([] { init::calculate_gain("selu"); }), "selu"));
}

namespace {
// A small graph touching most ops, in either precision; returns the output and the input gradient.
template <class T>
std::pair<Tensor<T>, Tensor<T>> chain(const Tensor<double>& x0, const Tensor<double>& w0) {
    auto x = Var<T>::leaf(x0.cast<T>());
    auto w = Var<T>::leaf(w0.cast<T>());
    Var<T> h = layer_norm(x, w, Var<T>(), T(1e-5));
    h = gelu(h);
    h = add(gelu_tanh(h), sigmoid(tanh(h)));
    h = transpose(reshape(h, Shape{4, 6, 5}), 1, 2);
    h = concat<T>({slice(h, 1, 0, 3), softmax(h)}, 1);
    h = log_softmax(permute(h, {2, 0, 1}));
    Var<T> c = cosine_similarity(h, exp(scale(h, T(0.5))));
    Var<T> out = add(mse(c, neg(c)), sum_all(l2_norm_rows(abs(h))));
    backward(out);
    return {out.value().clone(), x.grad().clone()};
}
}  // namespace

TEST_CASE("float and double agree on a chain of ops (forward and gradient)") {
    Rng rng(5);
    Tensor<double> x = random_tensor(rng, Shape{4, 30}, -2, 2);
    Tensor<double> w = random_tensor(rng, Shape{30}, 0.5, 1.5);
    auto [yd, gd] = chain<double>(x, w);
    auto [yf, gf] = chain<float>(x, w);
    CHECK(std::fabs(yf[0] - yd[0]) <= 1e-5 * std::fabs(yd[0]));
    double gmax = 0, err = 0;
    for (int64_t i = 0; i < gd.numel(); ++i) {
        gmax = std::max(gmax, std::fabs(gd[i]));
        err = std::max(err, std::fabs(double(gf[i]) - gd[i]));
    }
    CHECK(gmax > 0);
    CHECK(err <= 1e-4 * gmax);
}

TEST_CASE("threaded kernels give the same bits at 1 and 2 threads") {
    // 300 x 260 = 78000 elements: above kParallelElements, so 2 threads take the threaded path.
    Rng rng(9);
    Tensor<double> x0 = random_tensor(rng, Shape{300, 260}, -2, 2);
    Tensor<double> w0 = random_tensor(rng, Shape{260}, 0.5, 1.5);
    Tensor<double> up = random_tensor(rng, Shape{300, 260});
    auto run = [&](int threads) {
        set_num_threads(threads);
        auto x = Var<double>::leaf(x0.clone());
        auto w = Var<double>::leaf(w0.clone());
        Var<double> h = softmax(gelu(layer_norm(x, w, w, 1e-5)));
        Var<double> y = add(h, log_softmax(x));
        backward(y, up);
        std::vector<Tensor<double>> r = {y.value().clone(), x.grad().clone(), w.grad().clone()};
        return r;
    };
    auto one = run(1);
    auto two = run(2);
    set_num_threads(2);
    for (size_t k = 0; k < one.size(); ++k) {
        bool same = true;
        for (int64_t i = 0; i < one[k].numel(); ++i) same = same && one[k][i] == two[k][i];
        CHECK_MESSAGE(same, "result " << k << " differs between 1 and 2 threads");
    }
}

TEST_CASE("PyTorch fixtures: functional ops, losses and layer_norm match torch 1.13 in double and float") {
    // tests/data/fixtures/torch/*.safetensors: PyTorch reference cases (make_torch_fixtures.py,
    // torch 1.13, float64): input, output and d sum(output * upstream) / d input. Run through the same
    // runners as `sparsepose fixtures` (testing/fixtures_functional.hpp).
    fixtures::Registry reg;
    fixtures::add_functional_fixture_runners(reg);
    const int rows = check_torch_fixture_cases(reg, {"gelu_erf", "gelu_tanh", "relu", "tanh", "sigmoid", "softmax",
                                                     "log_softmax", "mse", "l2_rows", "cosine_distance", "layer_norm"});
    // 7 functional cases x 2 tensors + 3 losses x 3 + layer_norm x 4, in 2 precisions.
    CHECK(rows == 2 * (7 * 2 + 3 * 3 + 4));
}
}  // namespace test_ops
