#pragma once
// Activations: tanh, sigmoid, relu, leaky_relu, gelu (exact erf form) and gelu_tanh (PyTorch approximate='tanh').
//
// Shapes: x: any shape  ->  out: the same shape.
// The forward values are kernels::relu / gelu / gelu_tanh (core/kernels/activation.hpp); leaky_relu has
// no kernel (only the VAE-HMD baseline uses it, on the training path).
// Backward: gx += g * f'(x), element-wise. Threads: split above kParallelElements (elementwise.hpp);
// nothing here reduces, so results do not depend on the thread count.
#include <cmath>

#include "../kernels/activation.hpp"
#include "unary.hpp"

namespace sparsepose {

namespace detail {
// Logistic function without overflow for large |x|.
template <class T>
T stable_sigmoid(T v) {
    if (v >= T(0)) return T(1) / (T(1) + std::exp(-v));
    const T e = std::exp(v);
    return e / (T(1) + e);
}
// The GELU constants are the kernel library's (core/kernels/activation.hpp); 1/sqrt(2 pi) is the
// derivative's own.
using kernels::kGeluTanhCoef;
using kernels::kSqrt1_2;
using kernels::kSqrt2OverPi;
template <class T>
inline constexpr T kInvSqrt2Pi = T(0.39894228040143267793994605993438186847585863116493);
}  // namespace detail

// op: tanh
// out = tanh(x); d/dx = 1 - out^2
template <class T>
Var<T> tanh(const Var<T>& x) {
    return detail::unary_map("tanh", x, [](T v) { return std::tanh(v); }, [](T, T y) { return T(1) - y * y; });
}

// op: sigmoid
// out = 1 / (1 + exp(-x)); d/dx = out (1 - out)
template <class T>
Var<T> sigmoid(const Var<T>& x) {
    return detail::unary_map("sigmoid", x, [](T v) { return detail::stable_sigmoid(v); },
                             [](T, T y) { return y * (T(1) - y); });
}

// op: relu
// out = max(x, 0); d/dx = 1 for x > 0, else 0 (0 at the kink, as PyTorch)
template <class T>
Var<T> relu(const Var<T>& x) {
    return detail::unary_map("relu", x, [](T v) { return kernels::relu(v); },
                             [](T v, T) { return v > T(0) ? T(1) : T(0); });
}

// op: leaky_relu
// out = x for x > 0, slope x otherwise (PyTorch nn.LeakyReLU(negative_slope)); d/dx = 1 or slope
// (slope at the kink x = 0, as PyTorch)
template <class T>
Var<T> leaky_relu(const Var<T>& x, detail::same_t<T> slope = T(0.01)) {
    return detail::unary_map("leaky_relu", x, [slope](T v) { return v > T(0) ? v : slope * v; },
                             [slope](T v, T) { return v > T(0) ? T(1) : slope; });
}

// op: gelu
// out = x Phi(x) = 0.5 x (1 + erf(x / sqrt 2)); d/dx = Phi(x) + x phi(x), phi(x) = exp(-x^2/2) / sqrt(2 pi)
// Forward and backward run on whole ranges as Eigen array expressions (the forward is
// kernels::bias_activation's GELU, the tracker's), so erf and exp vectorise: as scalar libm calls per element
// they were 5 % of a paper-size prior training step.
template <class T>
Var<T> gelu(const Var<T>& x) {
    using A = Eigen::Array<T, Eigen::Dynamic, 1>;
    Tensor<T> out = Tensor<T>::uninitialized(x.shape());  // every element written below
    const T* px = x.value().data();
    T* po = out.data();
    detail::for_ranges(x.numel(), [&](int64_t b, int64_t e) {
        std::copy(px + b, px + e, po + b);
        kernels::bias_activation<T>(e - b, po + b, nullptr, kernels::Activation::gelu);
    });
    return make_result("gelu", std::move(out), needs_grad(x), [x](const Tensor<T>& g) {
        const T* pv = x.value().data();
        const T* pg = g.data();
        bool fresh = false;  // a new gradient buffer is written, an existing one added to
        T* gx = x.node()->grad_buffer_to_write(fresh).data();
        detail::for_ranges(g.numel(), [&](int64_t b, int64_t e) {
            Eigen::Map<const A> v(pv + b, e - b), gr(pg + b, e - b);
            Eigen::Map<A> dx(gx + b, e - b);
            auto grad = gr * (T(0.5) * (T(1) + (v * detail::kSqrt1_2<T>).erf()) +
                              v * detail::kInvSqrt2Pi<T> * (T(-0.5) * v * v).exp());
            if (fresh)
                dx = grad;
            else
                dx += grad;
        });
    });
}

// op: gelu_tanh
// out = 0.5 x (1 + tanh(u)), u = sqrt(2/pi) (x + 0.044715 x^3)  (PyTorch approximate='tanh');
// d/dx = 0.5 (1 + t) + 0.5 x (1 - t^2) sqrt(2/pi) (1 + 3 * 0.044715 x^2), t = tanh(u)
template <class T>
Var<T> gelu_tanh(const Var<T>& x) {
    return detail::unary_map(
        "gelu_tanh", x,
        [](T v) { return kernels::gelu_tanh(v); },
        [](T v, T) {
            const T u = detail::kSqrt2OverPi<T> * (v + detail::kGeluTanhCoef<T> * v * v * v);
            const T t = std::tanh(u);
            const T du = detail::kSqrt2OverPi<T> * (T(1) + T(3) * detail::kGeluTanhCoef<T> * v * v);
            return T(0.5) * (T(1) + t) + T(0.5) * v * (T(1) - t * t) * du;
        });
}

}  // namespace sparsepose
