#pragma once
// Reductions: sum and mean over everything, and over one dim.
#include "../tape.hpp"

namespace sparsepose {

// op: sum_all
// x: any shape -> out: [] (one element)
template <class T>
Var<T> sum_all(const Var<T>& x) {
    Tensor<T> out = Tensor<T>::scalar(x.value().array().sum());
    return make_result("sum_all", std::move(out), needs_grad(x), [x](const Tensor<T>& g) {
        x.node()->grad_buffer().array() += g[0];
    });
}

// op: mean_all
// x: any shape -> out: [] ; mean of all elements (0 elements: error)
template <class T>
Var<T> mean_all(const Var<T>& x) {
    const int64_t n = x.numel();
    if (n == 0) fail("mean_all: empty input ", x.shape().str());
    Tensor<T> out = Tensor<T>::scalar(x.value().array().sum() / T(n));
    return make_result("mean_all", std::move(out), needs_grad(x), [x, n](const Tensor<T>& g) {
        x.node()->grad_buffer().array() += g[0] / T(n);
    });
}

namespace detail {
// Views x as [outer, n, inner] around `axis`.
inline void split_axis(const Shape& s, int axis, int64_t& outer, int64_t& n, int64_t& inner) {
    outer = s.prod(0, axis);
    n = s[axis];
    inner = s.prod(axis + 1, s.rank());
}
inline Shape reduced_shape(const Shape& s, int axis, bool keepdim) { return keepdim ? s.with(axis, 1) : s.without(axis); }
}  // namespace detail

// op: sum
// x: [..., N, ...] -> out: the same without dim `axis` (or with it as 1 when keepdim)
template <class T>
Var<T> sum(const Var<T>& x, int axis, bool keepdim = false) {
    const int a = x.shape().normalize(axis);
    int64_t outer, n, inner;
    detail::split_axis(x.shape(), a, outer, n, inner);
    Tensor<T> out(detail::reduced_shape(x.shape(), a, keepdim));
    const T* px = x.value().data();
    T* po = out.data();
    for (int64_t o = 0; o < outer; ++o)
        for (int64_t k = 0; k < n; ++k)
            for (int64_t i = 0; i < inner; ++i) po[o * inner + i] += px[(o * n + k) * inner + i];
    return make_result("sum", std::move(out), needs_grad(x), [x, outer, n, inner](const Tensor<T>& g) {
        T* gx = x.node()->grad_buffer().data();
        for (int64_t o = 0; o < outer; ++o)
            for (int64_t k = 0; k < n; ++k)
                for (int64_t i = 0; i < inner; ++i) gx[(o * n + k) * inner + i] += g[o * inner + i];
    });
}

// op: mean
// x: [..., N, ...] -> out: mean over dim `axis`
template <class T>
Var<T> mean(const Var<T>& x, int axis, bool keepdim = false) {
    const int a = x.shape().normalize(axis);
    int64_t outer, n, inner;
    detail::split_axis(x.shape(), a, outer, n, inner);
    if (n == 0) fail("mean: dim ", axis, " of ", x.shape().str(), " is empty");
    Tensor<T> out(detail::reduced_shape(x.shape(), a, keepdim));
    const T* px = x.value().data();
    T* po = out.data();
    const T inv = T(1) / T(n);
    for (int64_t o = 0; o < outer; ++o)
        for (int64_t k = 0; k < n; ++k)
            for (int64_t i = 0; i < inner; ++i) po[o * inner + i] += px[(o * n + k) * inner + i] * inv;
    return make_result("mean", std::move(out), needs_grad(x), [x, outer, n, inner, inv](const Tensor<T>& g) {
        T* gx = x.node()->grad_buffer().data();
        for (int64_t o = 0; o < outer; ++o)
            for (int64_t k = 0; k < n; ++k)
                for (int64_t i = 0; i < inner; ++i) gx[(o * n + k) * inner + i] += g[o * inner + i] * inv;
    });
}

}  // namespace sparsepose
