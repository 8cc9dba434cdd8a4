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
}

}  // namespace sparsepose
