#pragma once
// softmax and log_softmax over the last dim, numerically stable (the row maximum is subtracted first).
//
// Shapes: x: [..., C] (rank >= 1)  ->  out: [..., C]; each of the R = numel / C rows is independent.
// Backward (per row, g = upstream):
//   softmax:     gx += y * (g - <g, y>)
//   log_softmax: gx += g - softmax(x) * sum(g)
// Masks: -inf entries are allowed (they get probability 0); a row that is entirely -inf, or holds
// +inf or NaN, throws (naming the op, the row and the shape) instead of producing NaN.
// The row kernels are kernels::softmax_row / log_softmax_row (core/kernels/softmax.hpp).
// Threads: rows are split across threads above kParallelElements elements; each row is reduced by one
// thread in a fixed order, so results do not depend on the thread count.
#include <cmath>
#include <limits>
#include <vector>

#include "../kernels/softmax.hpp"
#include "../tape.hpp"
#include "elementwise.hpp"

namespace sparsepose {

namespace detail {
// Row maximum of a softmax row; throws for rows softmax cannot normalise.
template <class T>
T softmax_row_max(const char* op, const Shape& s, int64_t r, const T* x, int64_t C) {
    T m = -std::numeric_limits<T>::infinity();
    for (int64_t j = 0; j < C; ++j) {
        if (std::isnan(x[j]) || x[j] == std::numeric_limits<T>::infinity())
            fail(op, ": input ", s.str(), " row ", r, " has a non-finite value ", x[j], " at column ", j);
        m = x[j] > m ? x[j] : m;
    }
    if (C > 0 && m == -std::numeric_limits<T>::infinity())
        fail(op, ": input ", s.str(), " row ", r, " is entirely -inf (nothing to normalise)");
    return m;
}

// Shared forward: log_space = false gives softmax, true gives log_softmax.
template <class T>
Tensor<T> softmax_forward(const char* op, const Tensor<T>& x, bool log_space) {
    if (x.rank() < 1) fail(op, ": needs at least one dim, got a scalar ", x.shape().str());
    const int64_t C = x.cols(), R = x.rows();
    Tensor<T> out = Tensor<T>::uninitialized(x.shape());  // every row written below
    const T* px = x.data();
    T* po = out.data();
    // Validate serially first: an exception must not leave an OpenMP region.
    for (int64_t r = 0; r < R; ++r) softmax_row_max(op, x.shape(), r, px + r * C, C);
    detail::for_rows(R, C, [&](int64_t r0, int64_t r1) {
        for (int64_t r = r0; r < r1; ++r) {
            std::copy(px + r * C, px + (r + 1) * C, po + r * C);
            if (log_space)
                kernels::log_softmax_row(C, po + r * C);
            else
                kernels::softmax_row(C, po + r * C);
        }
    });
    return out;
}
}  // namespace detail

// op: softmax
// x: [..., C] -> out: [..., C]; out = exp(x - max) / sum exp(x - max) over the last dim
template <class T>
Var<T> softmax(const Var<T>& x) {
    Tensor<T> out = detail::softmax_forward("softmax", x.value(), false);
    Tensor<T> y = out;
    return make_result("softmax", std::move(out), needs_grad(x), [x, y](const Tensor<T>& g) {
        const int64_t C = y.cols(), R = y.rows();
        T* gx = x.node()->grad_buffer().data();
        const T* py = y.data();
        const T* pg = g.data();
        detail::for_rows(R, C, [&](int64_t r0, int64_t r1) {
            for (int64_t r = r0; r < r1; ++r) {
                const T* yr = py + r * C;
                const T* gr = pg + r * C;
                T dot = 0;
                for (int64_t j = 0; j < C; ++j) dot += gr[j] * yr[j];
                T* gxr = gx + r * C;
                for (int64_t j = 0; j < C; ++j) gxr[j] += yr[j] * (gr[j] - dot);
            }
        });
    });
}

// op: log_softmax
// x: [..., C] -> out: [..., C]; out = (x - max) - log(sum exp(x - max)) over the last dim
template <class T>
Var<T> log_softmax(const Var<T>& x) {
    Tensor<T> out = detail::softmax_forward("log_softmax", x.value(), true);
    Tensor<T> y = out;
    return make_result("log_softmax", std::move(out), needs_grad(x), [x, y](const Tensor<T>& g) {
        const int64_t C = y.cols(), R = y.rows();
        T* gx = x.node()->grad_buffer().data();
        const T* py = y.data();
        const T* pg = g.data();
        detail::for_rows(R, C, [&](int64_t r0, int64_t r1) {
            for (int64_t r = r0; r < r1; ++r) {
                const T* yr = py + r * C;
                const T* gr = pg + r * C;
                T sg = 0;
                for (int64_t j = 0; j < C; ++j) sg += gr[j];
                T* gxr = gx + r * C;
                for (int64_t j = 0; j < C; ++j) gxr[j] += gr[j] - std::exp(yr[j]) * sg;
            }
        });
    });
}

}  // namespace sparsepose
