#pragma once
// Numerical gradient checks (docs/design.md, "The engine"), in double.
//
// gradcheck(name, fn, inputs, options):
//  1. every differentiable input becomes a leaf whose gradient STARTS at a random non-zero g0, so a
//     backward that overwrites instead of accumulating fails;
//  2. fn runs once; a fixed random upstream r is backpropagated; analytic = grad - g0;
//  3. for up to max_coords coordinates of each differentiable input (all of them when the input is
//     small), the numeric derivative of L(x) = <fn(x), r> by central differences, step
//     h = eps * max(1, |x_i|), in no-grad mode;
//  4. along `directions` random directions u over all inputs at once: <analytic, u> against
//     (L(x + h u) - L(x - h u)) / 2h (the whole-graph check models use).
// An element passes if |a - n| <= atol + rtol * |n|; a NaN or infinity anywhere fails.
// The report carries the worst element (input, index, both values).
#include <cmath>
#include <functional>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include "rng.hpp"
#include "tape.hpp"

#if defined(__FINITE_MATH_ONLY__) && __FINITE_MATH_ONLY__
#error "sparsepose gradcheck: do not build with -ffast-math / -ffinite-math-only: NaN checks would be folded away"
#endif

namespace sparsepose {

struct GradcheckOptions {
    double atol = 1e-8;
    double rtol = 1e-6;
    double eps = 1e-6;       // relative step: h = eps * max(1, |x|)
    int max_coords = 48;     // per input; coordinates are sampled evenly when the input is larger
    int directions = 2;      // random-direction checks over all inputs together
    uint64_t seed = 1;
};

struct GradcheckInput {
    std::string name;
    Tensor<double> value;        // perturbed in place during the check
    bool differentiable = true;  // false: masks, indices and other constants
    Tensor<double> grad;         // optional external gradient buffer (module parameters); else one is made

    GradcheckInput(std::string n, Tensor<double> v, bool diff = true)
        : name(std::move(n)), value(std::move(v)), differentiable(diff) {}
    GradcheckInput(std::string n, Tensor<double> v, Tensor<double> external_grad)
        : name(std::move(n)), value(std::move(v)), grad(std::move(external_grad)) {}
};

struct GradcheckReport {
    std::string name;
    std::string shape;
    double max_abs_err = 0;
    double max_rel_err = 0;
    int checked = 0;
    bool ok = true;
    std::string worst;   // where the largest violation (or error) is
    std::string error;   // exception text if fn threw

    std::string str() const {
        std::ostringstream os;
        os << name << " " << shape << ": " << (ok ? "PASS" : "FAIL") << " max_abs " << max_abs_err << " max_rel "
           << max_rel_err << " (" << checked << " values)";
        if (!worst.empty()) os << "; worst " << worst;
        if (!error.empty()) os << "; error: " << error;
        return os.str();
    }
};

using GradcheckFn = std::function<Var<double>(const std::vector<Var<double>>&)>;

namespace detail {
// <f(x+) - f(x-), r> / 2h, differencing element-wise first: the sum of many outputs would otherwise
// cancel catastrophically (L ~ 1e3 for a large matmul, rounding ~1e-13, divided by 2h ~ 2e-6).
inline double central_difference(const Tensor<double>& plus, const Tensor<double>& minus, const Tensor<double>& r,
                                 double h) {
    if (plus.shape() != minus.shape() || plus.shape() != r.shape())
        fail("gradcheck: the output shape changed between evaluations");
    double s = 0;
    for (int64_t i = 0; i < r.numel(); ++i) s += (plus[i] - minus[i]) * r[i];
    return s / (2 * h);
}
}  // namespace detail

inline GradcheckReport gradcheck(const std::string& name, const GradcheckFn& fn, std::vector<GradcheckInput> inputs,
                                 const GradcheckOptions& opt = GradcheckOptions()) {
    GradcheckReport rep;
    rep.name = name;
    {
        std::ostringstream os;
        for (size_t i = 0; i < inputs.size(); ++i) os << (i ? " " : "") << inputs[i].value.shape().str();
        rep.shape = os.str();
    }
    Rng rng(opt.seed);
    double worst_violation = -1;
    auto consider = [&](double a, double n, const std::string& where) {
        ++rep.checked;
        double abs_err = std::fabs(a - n);
        double rel_err = abs_err / std::max(std::fabs(n), 1e-300);
        bool finite = std::isfinite(a) && std::isfinite(n);
        bool pass = finite && abs_err <= opt.atol + opt.rtol * std::fabs(n);
        if (finite) {
            rep.max_abs_err = std::max(rep.max_abs_err, abs_err);
            if (abs_err > opt.atol) rep.max_rel_err = std::max(rep.max_rel_err, rel_err);
        } else {
            rep.max_abs_err = std::numeric_limits<double>::infinity();
        }
        double violation = finite ? abs_err - (opt.atol + opt.rtol * std::fabs(n)) : std::numeric_limits<double>::infinity();
        if (!pass) rep.ok = false;
        if (violation > worst_violation) {
            worst_violation = violation;
            std::ostringstream os;
            os.precision(12);
            os << where << ": analytic " << a << " numeric " << n;
            rep.worst = os.str();
        }
    };

    try {
        // Leaves, with gradients starting at random non-zero values.
        std::vector<Var<double>> vars;
        std::vector<Tensor<double>> g0(inputs.size());
        for (size_t i = 0; i < inputs.size(); ++i) {
            GradcheckInput& in = inputs[i];
            if (!in.differentiable) {
                vars.push_back(Var<double>::constant(in.value));
                continue;
            }
            if (!in.grad.defined()) in.grad = Tensor<double>(in.value.shape());
            for (int64_t k = 0; k < in.grad.numel(); ++k) in.grad[k] = rng.uniform(0.5, 1.5);
            g0[i] = in.grad.clone();
            vars.push_back(Var<double>::leaf(in.value, in.grad));
        }
        Tape<double>::active().clear();
        Var<double> out = fn(vars);
        Tensor<double> r(out.shape());
        for (int64_t k = 0; k < r.numel(); ++k) r[k] = rng.uniform(-1.0, 1.0);
        if (!out.requires_grad()) fail("gradcheck ", name, ": the output does not require a gradient");
        backward(out, r);
        for (int64_t k = 0; k < out.numel(); ++k)
            if (!std::isfinite(out.value()[k])) fail("gradcheck ", name, ": forward produced a non-finite value at ", k);

        std::vector<Tensor<double>> analytic(inputs.size());
        for (size_t i = 0; i < inputs.size(); ++i) {
            if (!inputs[i].differentiable) continue;
            analytic[i] = inputs[i].grad.clone();
            analytic[i].array() -= g0[i].array();
        }

        NoGradGuard no_grad;
        auto output = [&]() { return fn(vars).value().clone(); };  // clone: views would alias the input

        // Per-coordinate central differences.
        for (size_t i = 0; i < inputs.size(); ++i) {
            if (!inputs[i].differentiable) continue;
            Tensor<double>& x = inputs[i].value;
            int64_t n = x.numel();
            int64_t count = std::min<int64_t>(n, opt.max_coords);
            for (int64_t c = 0; c < count; ++c) {
                int64_t k = count == n ? c : (c * n) / count + static_cast<int64_t>(rng.below(
                                                                  static_cast<uint64_t>(std::max<int64_t>(n / count, 1))));
                if (k >= n) k = n - 1;
                double x0 = x[k];
                double h = opt.eps * std::max(1.0, std::fabs(x0));
                x[k] = x0 + h;
                Tensor<double> op = output();
                x[k] = x0 - h;
                Tensor<double> om = output();
                x[k] = x0;
                double numeric = detail::central_difference(op, om, r, h);
                consider(analytic[i][k], numeric, inputs[i].name + "[" + std::to_string(k) + "]");
            }
        }
        // Random directions over all differentiable inputs together.
        for (int d = 0; d < opt.directions; ++d) {
            std::vector<Tensor<double>> u(inputs.size());
            double a = 0;
            double scale = 1.0;
            for (size_t i = 0; i < inputs.size(); ++i) {
                if (!inputs[i].differentiable) continue;
                u[i] = Tensor<double>(inputs[i].value.shape());
                for (int64_t k = 0; k < u[i].numel(); ++k) {
                    u[i][k] = rng.uniform(-1.0, 1.0);
                    a += u[i][k] * analytic[i][k];
                    scale = std::max(scale, std::fabs(inputs[i].value[k]));
                }
            }
            double h = opt.eps * scale;
            auto shift = [&](double s) {
                for (size_t i = 0; i < inputs.size(); ++i)
                    if (inputs[i].differentiable) inputs[i].value.array() += s * u[i].array();
            };
            shift(h);
            Tensor<double> op = output();
            shift(-2 * h);
            Tensor<double> om = output();
            shift(h);
            consider(a, detail::central_difference(op, om, r, h), "direction " + std::to_string(d));
        }
    } catch (const std::exception& e) {
        rep.ok = false;
        rep.error = e.what();
    }
    Tape<double>::active().clear();
    return rep;
}

// One row of the gradient-check table: an op, one shape, how to make its inputs, and its tolerances.
struct GradcheckCase {
    std::string op;     // the op's name, as in its header's "// op: NAME" marker
    std::string label;  // shape or variant, e.g. "tiny", "large [70, 300] x [300, 90]"
    std::function<std::vector<GradcheckInput>(Rng&)> make_inputs;
    GradcheckFn fn;
    GradcheckOptions options;

    GradcheckReport run() const {
        Rng rng(options.seed * 7919 + 17);
        GradcheckReport r = gradcheck(op, fn, make_inputs(rng), options);
        r.name = op + " (" + label + ")";
        return r;
    }
};

// Helpers for building cases.
inline Tensor<double> random_tensor(Rng& rng, const Shape& shape, double lo = -1.0, double hi = 1.0) {
    Tensor<double> t(shape);
    for (int64_t i = 0; i < t.numel(); ++i) t[i] = rng.uniform(lo, hi);
    return t;
}
// Values in [lo, hi] with magnitude at least `gap` (keeps inputs away from kinks at 0).
inline Tensor<double> random_away_from_zero(Rng& rng, const Shape& shape, double gap = 0.1, double hi = 1.0) {
    Tensor<double> t(shape);
    for (int64_t i = 0; i < t.numel(); ++i) {
        double m = rng.uniform(gap, hi);
        t[i] = rng.uniform() < 0.5 ? -m : m;
    }
    return t;
}

}  // namespace sparsepose
