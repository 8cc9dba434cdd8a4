#pragma once
// Activations of the transformer's feed-forward: ReLU, GELU (exact, erf) and GELU (tanh approximation,
// PyTorch's approximate='tanh'), as scalar functions (what the autograd ops in core/ops/activation.hpp
// map) and as the fused row kernel x = act(x + bias) (the runtime's feed-forward).
//
// Shapes: x [n] (in place), bias [n] or null.
//   relu(v)      = max(v, 0)
//   gelu(v)      = 0.5 v (1 + erf(v / sqrt 2))
//   gelu_tanh(v) = 0.5 v (1 + tanh(sqrt(2/pi) (v + 0.044715 v^3)))
// bias_activation_ref is the same in double precision (the test oracle).
#include <cmath>
#include <cstdint>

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
    return T(0.5) * v * (T(1) + std::erf(v * kSqrt1_2<T>));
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

// x = act(x + bias), one switch per row (not per element).
template <class T>
void bias_activation(int64_t n, T* x, const T* bias, Activation a) {
    auto run = [&](auto f) {
        if (bias)
            for (int64_t j = 0; j < n; ++j) x[j] = f(x[j] + bias[j]);
        else
            for (int64_t j = 0; j < n; ++j) x[j] = f(x[j]);
    };
    switch (a) {
        case Activation::relu: run([](T v) { return relu(v); }); break;
        case Activation::gelu: run([](T v) { return gelu(v); }); break;
        case Activation::gelu_tanh: run([](T v) { return gelu_tanh(v); }); break;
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
