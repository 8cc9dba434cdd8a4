#pragma once
// Activations of the transformer's feed-forward: ReLU, GELU (exact, erf) and GELU (tanh approximation,
// PyTorch's approximate='tanh'), as scalar functions (what the autograd ops in core/ops/activation.hpp
// map) and as the fused row kernel x = act(x + bias) (the runtime's feed-forward).
//
// Shapes: x [n] (in place), bias [n] or null.
//   relu(v)      = max(v, 0)
//   gelu(v)      = 0.5 v (1 + erf(v / sqrt 2))
//   gelu_tanh(v) = 0.5 v (1 + tanh(sqrt(2/pi) (v + 0.044715 v^3)))
// erf: Eigen's (numext::erf / Array::erf from its SpecialFunctions module): for float a rational
// approximation accurate to a few ulp that vectorises (libm's erff is a scalar call per element, which
// was 7 % of the paper-size frame); for double std::erf. The row kernel evaluates whole rows as Eigen
// arrays, so GELU and tanh run on the SIMD units of the translation unit's ISA.
// bias_activation_ref is the same in double precision with std::erf / std::tanh (the test oracle).
#include <cmath>
#include <cstdint>

#include <Eigen/Core>
#include <unsupported/Eigen/SpecialFunctions>

namespace sparsepose::kernels {

enum class Activation { relu, gelu, gelu_tanh };

template <class T>
inline constexpr T kSqrt1_2 = T(0.70710678118654752440084436210484903928483593768847);
template <class T>
inline constexpr T kSqrt2OverPi = T(0.79788456080286535587989211986876373695171726232987);
template <class T>
inline constexpr T kGeluTanhCoef = T(0.044715);

template <class T>
T relu(T v) {
    return v > T(0) ? v : T(0);
}
template <class T>
T gelu(T v) {
    return T(0.5) * v * (T(1) + Eigen::numext::erf(v * kSqrt1_2<T>));
}
template <class T>
T gelu_tanh(T v) {
    return T(0.5) * v * (T(1) + std::tanh(kSqrt2OverPi<T> * (v + kGeluTanhCoef<T> * v * v * v)));
}

template <class T>
T activate(Activation a, T v) {
    switch (a) {
        case Activation::relu: return relu(v);
        case Activation::gelu: return gelu(v);
        case Activation::gelu_tanh: return gelu_tanh(v);
    }
    return v;
}

// x = act(x + bias) over a whole row, as Eigen array expressions (vectorised).
template <class T>
void bias_activation(int64_t n, T* x, const T* bias, Activation a) {
    using A = Eigen::Array<T, Eigen::Dynamic, 1>;
    Eigen::Map<A> v(x, n);
    if (bias) v += Eigen::Map<const A>(bias, n);
    switch (a) {
        case Activation::relu: v = v.max(T(0)); break;
        case Activation::gelu: v = T(0.5) * v * (T(1) + (v * kSqrt1_2<T>).erf()); break;
        case Activation::gelu_tanh:
            v = T(0.5) * v * (T(1) + (kSqrt2OverPi<T> * (v + kGeluTanhCoef<T> * v * v * v)).tanh());
            break;
    }
}

template <class T>
void bias_activation_ref(int64_t n, T* x, const T* bias, Activation a) {
    for (int64_t j = 0; j < n; ++j) {
        const double v = double(x[j]) + (bias ? double(bias[j]) : 0.0);
        double y = v;
        if (a == Activation::relu) y = v > 0 ? v : 0;
        if (a == Activation::gelu) y = 0.5 * v * (1 + std::erf(v / std::sqrt(2.0)));
        if (a == Activation::gelu_tanh) y = 0.5 * v * (1 + std::tanh(std::sqrt(2.0 / M_PI) * (v + 0.044715 * v * v * v)));
        x[j] = T(y);
    }
}

}  // namespace sparsepose::kernels
