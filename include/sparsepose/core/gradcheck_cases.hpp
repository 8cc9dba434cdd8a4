#pragma once
// The core ops' rows of the gradient-check table (see gradcheck_table.hpp for the whole table).
// Every op marked "// op: NAME" in a header under include/sparsepose/ needs at least one row with
// that name; tests/test_gradcheck_table.cpp scans the headers and fails otherwise.
// Each op is checked at a tiny shape and at a shape larger than its kernel's blocking.
#include <vector>

#include "gradcheck.hpp"
#include "ops.hpp"

namespace sparsepose {

namespace detail {
using Inputs = std::vector<GradcheckInput>;
using Vars = std::vector<Var<double>>;

inline GradcheckCase make_case(std::string op, std::string label, std::function<Inputs(Rng&)> make, GradcheckFn fn,
                               GradcheckOptions opt = GradcheckOptions()) {
    return GradcheckCase{std::move(op), std::move(label), std::move(make), std::move(fn), opt};
}
}  // namespace detail

// Rows for the unary, activation, softmax, layer-norm, shape, index, dropout and distance ops.
// "large" shapes have more than kParallelElements (65536) elements where the kernel can split work
// across threads, so the threaded path is the one checked; max_coords bounds their cost.
inline void add_core_op_gradcheck_cases(std::vector<GradcheckCase>& table) {
    using detail::Inputs;
    using detail::make_case;
    using detail::Vars;
    using MakeFn = std::function<Inputs(Rng&)>;
    auto uni = [](Shape s, double lo, double hi) -> MakeFn {
        return [s, lo, hi](Rng& r) { return Inputs{{"x", random_tensor(r, s, lo, hi)}}; };
    };
    auto away = [](Shape s) -> MakeFn {  // |x| >= 0.1: kinks at 0 stay more than 1e4 steps away
        return [s](Rng& r) { return Inputs{{"x", random_away_from_zero(r, s, 0.1, 2.0)}}; };
    };
    auto many = [](std::vector<Shape> shapes) -> MakeFn {
        return [shapes](Rng& r) {
            Inputs in;
            for (size_t k = 0; k < shapes.size(); ++k) in.push_back({"x" + std::to_string(k), random_tensor(r, shapes[k])});
            return in;
        };
    };
    GradcheckOptions big;  // large shapes: fewer sampled coordinates per input
    big.max_coords = 16;
    const Shape tiny{3, 4};
    const Shape large{256, 260};  // 66560 elements >= kParallelElements

    // Element-wise unary ops and activations: a tiny shape and a threaded one each.
    struct Unary {
        const char* name;
        GradcheckFn fn;
        std::function<MakeFn(Shape)> make;
    };
    auto ranged = [uni](double lo, double hi) { return [uni, lo, hi](Shape s) { return uni(s, lo, hi); }; };
    const std::vector<Unary> unary = {
        {"neg", [](const Vars& v) { return neg(v[0]); }, ranged(-1, 1)},
        {"scale", [](const Vars& v) { return scale(v[0], -2.5); }, ranged(-1, 1)},
        {"exp", [](const Vars& v) { return exp(v[0]); }, ranged(-2, 2)},
        {"log", [](const Vars& v) { return log(v[0]); }, ranged(0.3, 3)},
        {"sqrt", [](const Vars& v) { return sqrt(v[0]); }, ranged(0.3, 3)},
        {"pow", [](const Vars& v) { return pow(v[0], 2.5); }, ranged(0.3, 2)},
        {"abs", [](const Vars& v) { return abs(v[0]); }, away},
        {"tanh", [](const Vars& v) { return tanh(v[0]); }, ranged(-3, 3)},
        {"sigmoid", [](const Vars& v) { return sigmoid(v[0]); }, ranged(-6, 6)},
        {"relu", [](const Vars& v) { return relu(v[0]); }, away},
        {"leaky_relu", [](const Vars& v) { return leaky_relu(v[0], 0.01); }, away},
        // inside the bounds only (acos' grows to 71 at 0.9999); the linear parts have their own rows below
        {"acos_linear", [](const Vars& v) { return acos_linear(v[0], 1.0 - 1e-4); }, ranged(-0.95, 0.95)},
        {"gelu", [](const Vars& v) { return gelu(v[0]); }, ranged(-4, 4)},
        {"gelu_tanh", [](const Vars& v) { return gelu_tanh(v[0]); }, ranged(-4, 4)},
    };
    for (const Unary& u : unary) {
        table.push_back(make_case(u.name, "tiny " + tiny.str(), u.make(tiny), u.fn));
        table.push_back(make_case(u.name, "large " + large.str(), u.make(large), u.fn, big));
    }
    table.push_back(make_case("pow", "p = 3, negative base [3, 4]", uni(tiny, -2, 2),
                              [](const Vars& v) { return pow(v[0], 3.0); }));
    table.push_back(make_case("pow", "p = -1.5 [3, 4]", uni(tiny, 0.5, 2),
                              [](const Vars& v) { return pow(v[0], -1.5); }));
    table.push_back(make_case("acos_linear", "the linear continuations, |x| in [1 - 5e-5, 1.2] [3, 4]",
                              [](Rng& r) {
                                  Tensor<double> x = random_tensor(r, Shape{3, 4}, 1.0 - 5e-5, 1.2);
                                  for (int64_t i = 0; i < x.numel(); i += 2) x[i] = -x[i];
                                  return Inputs{{"x", x}};
                              },
                              [](const Vars& v) { return acos_linear(v[0], 1.0 - 1e-4); }));
    table.push_back(make_case("pow", "p = 2 [3, 4]", uni(tiny, -2, 2), [](const Vars& v) { return pow(v[0], 2.0); }));

    // softmax / log_softmax: rows split across threads in the large case.
    const Shape rows_large{300, 260};  // 78000 elements
    GradcheckFn sm = [](const Vars& v) { return softmax(v[0]); };
    GradcheckFn lsm = [](const Vars& v) { return log_softmax(v[0]); };
    table.push_back(make_case("softmax", "tiny [2, 5]", uni({2, 5}, -3, 3), sm));
    table.push_back(make_case("softmax", "3-D [2, 3, 4], large logits", uni({2, 3, 4}, -20, 20), sm));
    table.push_back(make_case("softmax", "large [300, 260]", uni(rows_large, -3, 3), sm, big));
    table.push_back(make_case("log_softmax", "tiny [2, 5]", uni({2, 5}, -3, 3), lsm));
    table.push_back(make_case("log_softmax", "3-D [2, 3, 4], large logits", uni({2, 3, 4}, -20, 20), lsm));
    table.push_back(make_case("log_softmax", "large [300, 260]", uni(rows_large, -3, 3), lsm, big));

    // layer_norm: affine, weight only, none; a threaded large case.
    auto ln_in = [](Shape x, bool w, bool b) -> MakeFn {
        return [x, w, b](Rng& r) {
            Inputs in{{"x", random_tensor(r, x, -2, 2)}};
            if (w) in.push_back({"weight", random_tensor(r, Shape{x[-1]}, 0.5, 1.5)});
            if (b) in.push_back({"bias", random_tensor(r, Shape{x[-1]})});
            return in;
        };
    };
    GradcheckFn ln_wb = [](const Vars& v) { return layer_norm(v[0], v[1], v[2], 1e-5); };
    table.push_back(make_case("layer_norm", "tiny [2, 5] affine", ln_in({2, 5}, true, true), ln_wb));
    table.push_back(make_case("layer_norm", "3-D [2, 3, 8] affine", ln_in({2, 3, 8}, true, true), ln_wb));
    table.push_back(make_case("layer_norm", "weight only [3, 6]", ln_in({3, 6}, true, false),
                              [](const Vars& v) { return layer_norm(v[0], v[1], Var<double>(), 1e-5); }));
    table.push_back(make_case("layer_norm", "no affine [3, 6], eps 0.1", ln_in({3, 6}, false, false),
                              [](const Vars& v) { return layer_norm(v[0], 0.1); }));
    table.push_back(make_case("layer_norm", "large [300, 260] affine", ln_in(rows_large, true, true), ln_wb, big));

    // dropout: the generator is re-seeded inside fn, so every evaluation draws the same mask.
    GradcheckFn drop = [](const Vars& v) {
        Rng rng(42);
        return dropout(v[0], 0.3, true, rng);
    };
    table.push_back(make_case("dropout", "train p = 0.3 [4, 5]", uni({4, 5}, -1, 1), drop));
    table.push_back(make_case("dropout", "train p = 0.3 large [256, 260]", uni(large, -1, 1), drop, big));
    table.push_back(make_case("dropout", "eval identity [3, 4]", uni(tiny, -1, 1), [](const Vars& v) {
        Rng rng(42);
        return dropout(v[0], 0.3, false, rng);
    }));

    // Shape ops.
    table.push_back(make_case("reshape", "tiny [2, 6] -> [3, 4]", uni({2, 6}, -1, 1),
                              [](const Vars& v) { return reshape(v[0], Shape{3, 4}); }));
    table.push_back(make_case("reshape", "large [64, 130] -> [130, 64]", uni({64, 130}, -1, 1),
                              [](const Vars& v) { return reshape(v[0], Shape{130, 64}); }, big));
    table.push_back(make_case("permute", "tiny [2, 3, 4] (2, 0, 1)", uni({2, 3, 4}, -1, 1),
                              [](const Vars& v) { return permute(v[0], {2, 0, 1}); }));
    table.push_back(make_case("permute", "6-D [2, 1, 2, 3, 1, 2] (5, 3, 1, 0, 2, 4)", uni({2, 1, 2, 3, 1, 2}, -1, 1),
                              [](const Vars& v) { return permute(v[0], {5, 3, 1, 0, 2, 4}); }));
    table.push_back(make_case("permute", "large [8, 40, 30] (1, 2, 0)", uni({8, 40, 30}, -1, 1),
                              [](const Vars& v) { return permute(v[0], {1, 2, 0}); }, big));
    table.push_back(make_case("transpose", "tiny [3, 4] (0, 1)", uni(tiny, -1, 1),
                              [](const Vars& v) { return transpose(v[0], 0, 1); }));
    table.push_back(make_case("transpose", "3-D [2, 3, 4] (0, -1)", uni({2, 3, 4}, -1, 1),
                              [](const Vars& v) { return transpose(v[0], 0, -1); }));
    table.push_back(make_case("transpose", "large [64, 130] (1, 0)", uni({64, 130}, -1, 1),
                              [](const Vars& v) { return transpose(v[0], 1, 0); }, big));
    table.push_back(make_case("slice", "axis 0 [5, 4] [1, 4)", uni({5, 4}, -1, 1),
                              [](const Vars& v) { return slice(v[0], 0, 1, 4); }));
    table.push_back(make_case("slice", "axis -1 [2, 3, 5] [-3, -1)", uni({2, 3, 5}, -1, 1),
                              [](const Vars& v) { return slice(v[0], -1, -3, -1); }));
    table.push_back(make_case("slice", "large [64, 130] axis 1 [10, 120)", uni({64, 130}, -1, 1),
                              [](const Vars& v) { return slice(v[0], 1, 10, 120); }, big));
    GradcheckFn cat1 = [](const Vars& v) { return concat(v, 1); };
    GradcheckFn cat0 = [](const Vars& v) { return concat(v, 0); };
    table.push_back(make_case("concat", "axis 1 [2, 3] [2, 1] [2, 4]", many({{2, 3}, {2, 1}, {2, 4}}), cat1));
    table.push_back(make_case("concat", "axis 0 [1, 3] [2, 3]", many({{1, 3}, {2, 3}}), cat0));
    table.push_back(make_case("concat", "large axis 0 [64, 130] [30, 130]", many({{64, 130}, {30, 130}}), cat0, big));
    for (int axis : {0, 1, -1}) {
        table.push_back(make_case("stack", "axis " + std::to_string(axis) + " 3 x [2, 3]", many({{2, 3}, {2, 3}, {2, 3}}),
                                  [axis](const Vars& v) { return stack(v, axis); }));
    }
    table.push_back(make_case("stack", "large axis 1 2 x [64, 130]", many({{64, 130}, {64, 130}}),
                              [](const Vars& v) { return stack(v, 1); }, big));

    // Indexing (repeated indices: the backward must sum them).
    table.push_back(make_case("index_select", "axis 0 [4, 3] (2, 0, 2, 3)", uni({4, 3}, -1, 1),
                              [](const Vars& v) { return index_select(v[0], 0, {2, 0, 2, 3}); }));
    table.push_back(make_case("index_select", "axis -1 [2, 3, 4] (3, 1, 1)", uni({2, 3, 4}, -1, 1),
                              [](const Vars& v) { return index_select(v[0], -1, {3, 1, 1}); }));
    std::vector<int64_t> many_idx;
    for (int64_t k = 0; k < 400; ++k) many_idx.push_back((k * 7) % 300);
    table.push_back(make_case("index_select", "large [300, 260] axis 0, 400 indices", uni(rows_large, -1, 1),
                              [many_idx](const Vars& v) { return index_select(v[0], 0, many_idx); }, big));
    auto gather_case = [&](std::string label, Shape xs, int dim, Shape is, GradcheckOptions opt) {
        IndexTensor index(is, std::vector<int64_t>(static_cast<size_t>(is.numel())));
        const int d = xs.normalize(dim);
        for (size_t e = 0; e < index.values.size(); ++e)
            index.values[e] = static_cast<int64_t>((e * 5 + e / 3) % static_cast<size_t>(xs[d]));
        table.push_back(make_case("gather", label, uni(xs, -1, 1),
                                  [index, dim](const Vars& v) { return gather(v[0], dim, index); }, opt));
    };
    gather_case("dim 1 [3, 4] index [3, 6]", {3, 4}, 1, {3, 6}, GradcheckOptions());
    gather_case("dim 0 [3, 4] index [2, 2]", {3, 4}, 0, {2, 2}, GradcheckOptions());
    gather_case("dim -1 [2, 3, 5] index [2, 2, 4]", {2, 3, 5}, -1, {2, 2, 4}, GradcheckOptions());
    gather_case("large dim 1 [300, 260] index [300, 300]", rows_large, 1, {300, 300}, big);

    // Distances and errors.
    GradcheckFn cosf = [](const Vars& v) { return cosine_similarity(v[0], v[1]); };
    table.push_back(make_case("cosine_similarity", "tiny [3, 5]", many({{3, 5}, {3, 5}}), cosf));
    table.push_back(make_case("cosine_similarity", "1-D [6] -> []", many({{6}, {6}}), cosf));
    table.push_back(make_case("cosine_similarity", "clamped: norms ~1e-5, eps 1e-8 [2, 3]",
                              [](Rng& r) {
                                  return Inputs{{"a", random_tensor(r, Shape{2, 3}, 5e-6, 1.5e-5)},
                                                {"b", random_tensor(r, Shape{2, 3}, -1.5e-5, -5e-6)}};
                              },
                              cosf));
    table.push_back(make_case("cosine_similarity", "large [300, 260]", many({rows_large, rows_large}), cosf, big));
    GradcheckFn l2f = [](const Vars& v) { return l2_norm_rows(v[0]); };
    table.push_back(make_case("l2_norm_rows", "tiny [3, 5]", uni({3, 5}, -1, 1), l2f));
    table.push_back(make_case("l2_norm_rows", "large [300, 260]", uni(rows_large, -1, 1), l2f, big));
    GradcheckFn sqf = [](const Vars& v) { return squared_error(v[0], v[1]); };
    GradcheckFn msef = [](const Vars& v) { return mse(v[0], v[1]); };
    table.push_back(make_case("squared_error", "tiny [3, 4]", many({tiny, tiny}), sqf));
    table.push_back(make_case("squared_error", "large [256, 260]", many({large, large}), sqf, big));
    table.push_back(make_case("mse", "tiny [3, 4]", many({tiny, tiny}), msef));
    table.push_back(make_case("mse", "large [256, 260]", many({large, large}), msef, big));
}

inline void add_core_gradcheck_cases(std::vector<GradcheckCase>& table) {
    using detail::Inputs;
    using detail::make_case;
    using detail::Vars;
    auto rnd = [](Shape s) { return [s](Rng& r) { return Inputs{{"x", random_tensor(r, s)}}; }; };
    auto rnd2 = [](Shape a, Shape b) {
        return [a, b](Rng& r) { return Inputs{{"a", random_tensor(r, a)}, {"b", random_tensor(r, b)}}; };
    };
    auto rnd2_pos = [](Shape a, Shape b) {  // b bounded away from zero (division)
        return [a, b](Rng& r) { return Inputs{{"a", random_tensor(r, a)}, {"b", random_away_from_zero(r, b, 0.5, 1.5)}}; };
    };

    // Binary element-wise ops, each broadcast kind, both operand orders.
    struct Bin {
        const char* name;
        Var<double> (*f)(const Var<double>&, const Var<double>&);
    };
    const Bin bins[] = {{"add", &add<double>}, {"sub", &sub<double>}, {"mul", &mul<double>}, {"div", &div<double>}};
    for (const Bin& b : bins) {
        auto f = b.f;
        GradcheckFn fn = [f](const Vars& v) { return f(v[0], v[1]); };
        bool is_div = std::string(b.name) == "div";
        auto mk = [&](Shape x, Shape y) -> std::function<Inputs(Rng&)> {
            if (is_div) return rnd2_pos(x, y);
            return rnd2(x, y);
        };
        table.push_back(make_case(b.name, "same [2, 3]", mk({2, 3}, {2, 3}), fn));
        table.push_back(make_case(b.name, "scalar [2, 3] x []", mk({2, 3}, {}), fn));
        table.push_back(make_case(b.name, "row [2, 3] x [3]", mk({2, 3}, {3}), fn));
        table.push_back(make_case(b.name, "row first [3] x [2, 3]", mk({3}, {2, 3}), fn));
        table.push_back(make_case(b.name, "large [64, 130] x [130]", mk({64, 130}, {130}), fn));
    }

    GradcheckFn matmul_fn = [](const Vars& v) { return matmul(v[0], v[1]); };
    table.push_back(make_case("matmul", "tiny [2, 3] x [3, 4]", rnd2({2, 3}, {3, 4}), matmul_fn));
    table.push_back(make_case("matmul", "large [70, 300] x [300, 90]", rnd2({70, 300}, {300, 90}), matmul_fn));

    GradcheckFn bmm_fn = [](const Vars& v) { return bmm(v[0], v[1]); };
    table.push_back(make_case("bmm", "tiny [2, 2, 3] x [2, 3, 2]", rnd2({2, 2, 3}, {2, 3, 2}), bmm_fn));
    table.push_back(make_case("bmm", "large [2, 3, 61, 64] x [2, 3, 64, 61]", rnd2({2, 3, 61, 64}, {2, 3, 64, 61}),
                              bmm_fn));

    GradcheckFn linear_fn = [](const Vars& v) { return linear(v[0], v[1], v[2]); };
    auto lin_in = [](Shape x, int64_t o) {
        return [x, o](Rng& r) {
            return Inputs{{"x", random_tensor(r, x)},
                          {"weight", random_tensor(r, Shape{o, x[-1]})},
                          {"bias", random_tensor(r, Shape{o})}};
        };
    };
    table.push_back(make_case("linear", "tiny [2, 3] -> 4", lin_in({2, 3}, 4), linear_fn));
    table.push_back(make_case("linear", "3-D [2, 3, 5] -> 4", lin_in({2, 3, 5}, 4), linear_fn));
    table.push_back(make_case("linear", "large [61, 300] -> 140", lin_in({61, 300}, 140), linear_fn));
    table.push_back(make_case("linear", "no bias [4, 3] -> 2",
                              [](Rng& r) {
                                  return Inputs{{"x", random_tensor(r, Shape{4, 3})},
                                                {"weight", random_tensor(r, Shape{2, 3})}};
                              },
                              [](const Vars& v) { return linear(v[0], v[1]); }));

    table.push_back(make_case("sum_all", "tiny [2, 3]", rnd({2, 3}), [](const Vars& v) { return sum_all(v[0]); }));
    table.push_back(make_case("sum_all", "large [100, 300]", rnd({100, 300}), [](const Vars& v) { return sum_all(v[0]); }));
    table.push_back(make_case("mean_all", "tiny [2, 3]", rnd({2, 3}), [](const Vars& v) { return mean_all(v[0]); }));
    table.push_back(make_case("mean_all", "large [100, 300]", rnd({100, 300}), [](const Vars& v) { return mean_all(v[0]); }));
    for (int axis : {0, 1, -1}) {
        std::string lab = "axis " + std::to_string(axis) + " [2, 3, 4]";
        table.push_back(make_case("sum", lab, rnd({2, 3, 4}), [axis](const Vars& v) { return sum(v[0], axis); }));
        table.push_back(make_case("mean", lab, rnd({2, 3, 4}), [axis](const Vars& v) { return mean(v[0], axis, true); }));
    }
    table.push_back(make_case("sum", "large axis 1 [8, 200, 40]", rnd({8, 200, 40}), [](const Vars& v) { return sum(v[0], 1); }));
    table.push_back(make_case("mean", "large axis 1 [8, 200, 40]", rnd({8, 200, 40}), [](const Vars& v) { return mean(v[0], 1); }));

    add_core_op_gradcheck_cases(table);
}

}  // namespace sparsepose
