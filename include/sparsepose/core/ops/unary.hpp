#pragma once
// Element-wise unary math: neg, scale (times a constant), exp, log, sqrt, pow (constant exponent), abs,
// acos_linear (acos, continued linearly near +-1).
//
// Shapes: x: any shape  ->  out: the same shape.
// Backward: gx += g * f'(x), element-wise. Threads: split above kParallelElements (elementwise.hpp);
// no op here reduces, so results do not depend on the thread count.
// Domains: log needs x > 0, sqrt x >= 0, pow a non-negative base for a non-integer exponent and a
// non-zero base for a negative exponent; anything else throws (naming the op, the index and the value)
// instead of returning NaN. At x = 0 the derivative of sqrt (and of pow with 0 < p < 1) is +infinite,
// as in PyTorch: use l2_norm_rows (distance.hpp) for norms, whose gradient at 0 is safe.
#include <cmath>

#include "../tape.hpp"
#include "elementwise.hpp"

namespace sparsepose {

namespace detail {
// out = f(x) element-wise; backward gx += g * dfdx(x_i, out_i).
template <class T, class F, class D>
Var<T> unary_map(const char* op, const Var<T>& x, F f, D dfdx) {
    Tensor<T> out = Tensor<T>::uninitialized(x.shape());  // every element written below
    detail::map_into(x.value().data(), out.data(), x.numel(), f);
    Tensor<T> y = out;  // shallow: the backward reads the output values
    return make_result(op, std::move(out), needs_grad(x), [x, y, dfdx](const Tensor<T>& g) {
        const T* px = x.value().data();
        const T* py = y.data();
        detail::write_or_accumulate_scaled(*x.node(), g, [&](int64_t i) { return dfdx(px[i], py[i]); });
    });
}

// Throws "<op>: ... x[i] = v (shape)" for the first element where bad(v) holds.
template <class T, class Bad>
void check_domain(const char* op, const Var<T>& x, Bad bad, const char* need) {
    const T* p = x.value().data();
    const int64_t n = x.numel();
    for (int64_t i = 0; i < n; ++i)
        if (bad(p[i]))
            fail(op, ": input ", x.shape().str(), " has x[", i, "] = ", p[i], "; ", need);
}
}  // namespace detail

// op: neg
// out = -x
template <class T>
Var<T> neg(const Var<T>& x) {
    return detail::unary_map("neg", x, [](T v) { return -v; }, [](T, T) { return T(-1); });
}

// op: scale
// out = c * x for a constant c (no gradient flows to c)
template <class T>
Var<T> scale(const Var<T>& x, detail::same_t<T> c) {
    return detail::unary_map("scale", x, [c](T v) { return c * v; }, [c](T, T) { return c; });
}

// op: exp
// out = exp(x); d/dx = out
template <class T>
Var<T> exp(const Var<T>& x) {
    return detail::unary_map("exp", x, [](T v) { return std::exp(v); }, [](T, T y) { return y; });
}

// op: log
// out = log(x), x > 0; d/dx = 1 / x
template <class T>
Var<T> log(const Var<T>& x) {
    detail::check_domain("log", x, [](T v) { return !(v > T(0)); }, "log needs x > 0");
    return detail::unary_map("log", x, [](T v) { return std::log(v); }, [](T v, T) { return T(1) / v; });
}

// op: sqrt
// out = sqrt(x), x >= 0; d/dx = 1 / (2 out) (+inf at x = 0)
template <class T>
Var<T> sqrt(const Var<T>& x) {
    detail::check_domain("sqrt", x, [](T v) { return !(v >= T(0)); }, "sqrt needs x >= 0");
    return detail::unary_map("sqrt", x, [](T v) { return std::sqrt(v); }, [](T, T y) { return T(0.5) / y; });
}

// op: pow
// out = x^p for a constant exponent p; d/dx = p x^(p-1) (0 when p = 0)
template <class T>
Var<T> pow(const Var<T>& x, detail::same_t<T> p) {
    if (!std::isfinite(p)) fail("pow: exponent ", p, " is not finite (input ", x.shape().str(), ")");
    const bool integral = std::floor(p) == p;
    if (!integral)
        detail::check_domain("pow", x, [](T v) { return !(v >= T(0)); },
                             "a non-integer exponent needs x >= 0");
    if (p < T(0)) detail::check_domain("pow", x, [](T v) { return v == T(0); }, "a negative exponent needs x != 0");
    if (p == T(0))
        return detail::unary_map("pow", x, [](T) { return T(1); }, [](T, T) { return T(0); });
    if (p == T(1)) return detail::unary_map("pow", x, [](T v) { return v; }, [](T, T) { return T(1); });
    if (p == T(2))
        return detail::unary_map("pow", x, [](T v) { return v * v; }, [](T v, T) { return T(2) * v; });
    return detail::unary_map("pow", x, [p](T v) { return std::pow(v, p); },
                             [p](T v, T) { return p * std::pow(v, p - T(1)); });
}

// op: abs
// out = |x|; d/dx = sign(x), 0 at x = 0 (PyTorch's choice of subgradient)
template <class T>
Var<T> abs(const Var<T>& x) {
    return detail::unary_map("abs", x, [](T v) { return std::fabs(v); },
                             [](T v, T) { return v > T(0) ? T(1) : (v < T(0) ? T(-1) : T(0)); });
}

// op: acos_linear
// out = acos(x) for |x| <= bound, continued linearly beyond: acos(b) + acos'(b) (x - b) at the crossed
// bound b = +-bound (pytorch3d's acos_linear_extrapolation with bounds (-bound, bound); VAE-HMD's rotation
// loss uses bound 1 - 1e-4). acos'(x) = -1 / sqrt(1 - x^2) is infinite at +-1; the continuation keeps the
// gradient finite for x = +-1 (identical rotations) and defined for |x| > 1 (rounding). 0 < bound < 1.
template <class T>
Var<T> acos_linear(const Var<T>& x, detail::same_t<T> bound) {
    if (!(bound > T(0) && bound < T(1))) fail("acos_linear: bound must be in (0, 1), got ", bound);
    const T slope = T(-1) / std::sqrt(T(1) - bound * bound);  // acos'(+-bound)
    const T hi = std::acos(bound), lo = std::acos(-bound);
    return detail::unary_map(
        "acos_linear", x,
        [=](T v) {
            if (v > bound) return hi + slope * (v - bound);
            if (v < -bound) return lo + slope * (v + bound);
            return std::acos(v);
        },
        [=](T v, T) { return v > bound || v < -bound ? slope : T(-1) / std::sqrt(T(1) - v * v); });
}

}  // namespace sparsepose
