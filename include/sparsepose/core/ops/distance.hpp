#pragma once
// Distances and errors: cosine_similarity and l2_norm_rows over the last dim, squared_error
// (element-wise) and mse (its mean).
//
// Shapes:
//   cosine_similarity(a [..., C], b [..., C], eps = 1e-8) -> [...]
//     cos = <a, b> / max(||a|| ||b||, eps)   (the form the brief gives for PyTorch's F.cosine_similarity;
//     identical to it whenever ||a|| ||b|| > eps). Backward, unclamped: ga += g (b / d - cos a / ||a||^2),
//     gb += g (a / d - cos b / ||b||^2) with d = ||a|| ||b||; clamped (d = eps, a constant): ga += g b / eps,
//     gb += g a / eps. The losses use mean(1 - cos).
//   l2_norm_rows(x [..., C]) -> [...],  ||x||_2 per row. Backward: gx += g x / ||x|| for a non-zero row;
//     a zero row gets gradient 0 (the minimum-norm subgradient, as PyTorch's norm backward), never NaN.
//   squared_error(a, b) -> a's shape, (a - b)^2 element-wise; ga += 2 (a - b) g, gb -= 2 (a - b) g.
//   mse(a, b) -> [], mean((a - b)^2) over all elements; ga += 2 (a - b) g / n, gb -= the same.
// a and b must have equal shapes (the message names the op and both shapes).
// Threads: row ops split rows, element-wise ones split elements (above kParallelElements); the sum in
// mse is one serial loop (accumulated in double), so every result is independent of the thread count.
#include <cmath>
#include <vector>

#include "../tape.hpp"
#include "elementwise.hpp"

namespace sparsepose {

namespace detail {
inline void check_same_shape(const char* op, const Shape& a, const Shape& b) {
    if (a != b) fail(op, ": a ", a.str(), " and b ", b.str(), " must have the same shape");
}
}  // namespace detail

// op: cosine_similarity
template <class T>
Var<T> cosine_similarity(const Var<T>& a, const Var<T>& b, detail::same_t<T> eps = T(1e-8)) {
    detail::check_same_shape("cosine_similarity", a.shape(), b.shape());
    if (a.rank() < 1) fail("cosine_similarity: needs a [..., C], got a scalar ", a.shape().str());
    if (!(eps > T(0))) fail("cosine_similarity: eps must be > 0, got ", eps);
    const int64_t C = a.dim(-1), R = a.shape().without(-1).numel();
    Tensor<T> out(a.shape().without(-1));
    Tensor<T> denom(Shape{R});  // max(||a|| ||b||, eps)
    Tensor<T> na2(Shape{R}), nb2(Shape{R});
    const T* pa = a.value().data();
    const T* pb = b.value().data();
    T* po = out.data();
    detail::for_rows(R, C, [&](int64_t r0, int64_t r1) {
        for (int64_t r = r0; r < r1; ++r) {
            const T* ar = pa + r * C;
            const T* br = pb + r * C;
            T w = 0, s1 = 0, s2 = 0;
            for (int64_t j = 0; j < C; ++j) {
                w += ar[j] * br[j];
                s1 += ar[j] * ar[j];
                s2 += br[j] * br[j];
            }
            const T n = std::sqrt(s1) * std::sqrt(s2);
            const T d = n > eps ? n : eps;
            denom[r] = d;
            na2[r] = s1;
            nb2[r] = s2;
            po[r] = w / d;
        }
    });
    Tensor<T> cosv = out;
    return make_result("cosine_similarity", std::move(out), needs_grad(a, b),
                       [a, b, cosv, denom, na2, nb2, C, R, eps](const Tensor<T>& g) {
        const T* pa = a.value().data();
        const T* pb = b.value().data();
        T* ga = a.requires_grad() ? a.node()->grad_buffer().data() : nullptr;
        T* gb = b.requires_grad() ? b.node()->grad_buffer().data() : nullptr;
        detail::for_rows(R, C, [&](int64_t r0, int64_t r1) {
            for (int64_t r = r0; r < r1; ++r) {
                const T* ar = pa + r * C;
                const T* br = pb + r * C;
                const T gr = g[r], d = denom[r];
                const bool clamped = !(d > eps);
                const T ca = clamped ? T(0) : cosv[r] / na2[r];
                const T cb = clamped ? T(0) : cosv[r] / nb2[r];
                if (ga)
                    for (int64_t j = 0; j < C; ++j) ga[r * C + j] += gr * (br[j] / d - ca * ar[j]);
                if (gb)
                    for (int64_t j = 0; j < C; ++j) gb[r * C + j] += gr * (ar[j] / d - cb * br[j]);
            }
        });
    });
}

// op: l2_norm_rows
template <class T>
Var<T> l2_norm_rows(const Var<T>& x) {
    if (x.rank() < 1) fail("l2_norm_rows: needs x [..., C], got a scalar ", x.shape().str());
    const int64_t C = x.dim(-1), R = x.shape().without(-1).numel();
    Tensor<T> out(x.shape().without(-1));
    const T* px = x.value().data();
    T* po = out.data();
    detail::for_rows(R, C, [&](int64_t r0, int64_t r1) {
        for (int64_t r = r0; r < r1; ++r) {
            T s = 0;
            for (int64_t j = 0; j < C; ++j) s += px[r * C + j] * px[r * C + j];
            po[r] = std::sqrt(s);
        }
    });
    Tensor<T> norms = out;
    return make_result("l2_norm_rows", std::move(out), needs_grad(x), [x, norms, C, R](const Tensor<T>& g) {
        const T* px = x.value().data();
        T* gx = x.node()->grad_buffer().data();
        detail::for_rows(R, C, [&](int64_t r0, int64_t r1) {
            for (int64_t r = r0; r < r1; ++r) {
                const T n = norms[r];
                if (!(n > T(0))) continue;  // zero row: subgradient 0
                const T f = g[r] / n;
                for (int64_t j = 0; j < C; ++j) gx[r * C + j] += f * px[r * C + j];
            }
        });
    });
}

namespace detail {
// ga += s * (a - b) * g_i, gb -= the same, where g_i = g[i] (per_element) or g[0].
template <class T>
void accumulate_diff_grad(const Var<T>& a, const Var<T>& b, const T* g, bool per_element, T s) {
    const T* pa = a.value().data();
    const T* pb = b.value().data();
    T* ga = a.requires_grad() ? a.node()->grad_buffer().data() : nullptr;
    T* gb = b.requires_grad() ? b.node()->grad_buffer().data() : nullptr;
    detail::for_ranges(a.numel(), [&](int64_t i0, int64_t i1) {
        for (int64_t i = i0; i < i1; ++i) {
            const T v = s * (pa[i] - pb[i]) * (per_element ? g[i] : g[0]);
            if (ga) ga[i] += v;
            if (gb) gb[i] -= v;
        }
    });
}
}  // namespace detail

// op: squared_error
template <class T>
Var<T> squared_error(const Var<T>& a, const Var<T>& b) {
    detail::check_same_shape("squared_error", a.shape(), b.shape());
    Tensor<T> out(a.shape());
    const T* pa = a.value().data();
    const T* pb = b.value().data();
    T* po = out.data();
    detail::for_ranges(a.numel(), [&](int64_t i0, int64_t i1) {
        for (int64_t i = i0; i < i1; ++i) po[i] = (pa[i] - pb[i]) * (pa[i] - pb[i]);
    });
    return make_result("squared_error", std::move(out), needs_grad(a, b), [a, b](const Tensor<T>& g) {
        detail::accumulate_diff_grad(a, b, g.data(), true, T(2));
    });
}

// op: mse
template <class T>
Var<T> mse(const Var<T>& a, const Var<T>& b) {
    detail::check_same_shape("mse", a.shape(), b.shape());
    const int64_t n = a.numel();
    if (n == 0) fail("mse: empty inputs ", a.shape().str());
    const T* pa = a.value().data();
    const T* pb = b.value().data();
    double s = 0;  // serial, in double: deterministic and accurate for float inputs too
    for (int64_t i = 0; i < n; ++i) {
        const double d = static_cast<double>(pa[i]) - static_cast<double>(pb[i]);
        s += d * d;
    }
    Tensor<T> out = Tensor<T>::scalar(static_cast<T>(s / static_cast<double>(n)));
    return make_result("mse", std::move(out), needs_grad(a, b), [a, b, n](const Tensor<T>& g) {
        detail::accumulate_diff_grad(a, b, g.data(), false, T(2) / T(n));
    });
}

}  // namespace sparsepose
