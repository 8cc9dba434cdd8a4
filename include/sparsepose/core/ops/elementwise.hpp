#pragma once
// Element-wise and row-wise kernel drivers shared by the unary, activation, softmax, layer-norm and
// distance ops (not ops themselves).
//
//  - for_ranges(n, f): calls f(begin, end) over [0, n). At or above kParallelElements elements, outside
//    any parallel region and with more than one thread, it opens ONE OpenMP region and gives each thread
//    one contiguous static chunk; below that it is a plain loop (one region per tiny op would cost more
//    than the op, docs/design.md, Threads).
//  - for_rows(rows, cols, f): the same over rows of a [rows, cols] view, f(row_begin, row_end); a row is
//    never split, so a per-row reduction (softmax, layer norm, norms) is done by one thread in a fixed
//    order and the result does not depend on the thread count.
// Neither driver ever reduces across chunks: all the ops built on them are deterministic.
#include <cstdint>
#include <utility>

#include "../parallel.hpp"
#include "../tape.hpp"

namespace sparsepose {

// Element count from which element-wise kernels split work across threads.
inline constexpr int64_t kParallelElements = int64_t(1) << 16;

namespace detail {

// Makes a scalar parameter non-deduced, so scale(x_float, 0.5) binds 0.5 to float.
template <class T>
struct nondeduced {
    using type = T;
};
template <class T>
using same_t = typename nondeduced<T>::type;

// Splits [0, n) into nt contiguous chunks and calls f(begin, end) on each (in parallel when enabled).
template <class F>
void for_chunks(int64_t n, int64_t work, F&& f) {
#ifdef _OPENMP
    const int nt = num_threads();
    if (work >= kParallelElements && nt > 1 && n > 1 && !in_parallel_region()) {
#pragma omp parallel num_threads(nt)
        {
            const int64_t t = omp_get_thread_num();
            const int64_t team = omp_get_num_threads();
            const int64_t b = n * t / team;
            const int64_t e = n * (t + 1) / team;
            if (b < e) f(b, e);
        }
        return;
    }
#else
    (void)work;
#endif
    if (n > 0) f(int64_t(0), n);
}

template <class F>
void for_ranges(int64_t n, F&& f) {
    for_chunks(n, n, std::forward<F>(f));
}

template <class F>
void for_rows(int64_t rows, int64_t cols, F&& f) {
    for_chunks(rows, rows * cols, std::forward<F>(f));
}

// out[i] = f(x[i]) for a contiguous buffer.
template <class T, class F>
void map_into(const T* x, T* out, int64_t n, F f) {
    for_ranges(n, [&](int64_t b, int64_t e) {
        for (int64_t i = b; i < e; ++i) out[i] = f(x[i]);
    });
}

// gx[i] += g[i] * d(i) for a contiguous buffer (d gives the local derivative at element i).
template <class T, class D>
void accumulate_scaled(T* gx, const T* g, int64_t n, D d) {
    for_ranges(n, [&](int64_t b, int64_t e) {
        for (int64_t i = b; i < e; ++i) gx[i] += g[i] * d(i);
    });
}

// x's gradient (+)= g[i] * d(i): written when x has no gradient buffer yet (Node::grad_buffer_to_write),
// added to the earlier contributions otherwise.
template <class T, class D>
void write_or_accumulate_scaled(Node<T>& x, const Tensor<T>& g, D d) {
    bool fresh = false;
    T* gx = x.grad_buffer_to_write(fresh).data();
    const T* pg = g.data();
    if (!fresh) {
        accumulate_scaled(gx, pg, g.numel(), d);
        return;
    }
    for_ranges(g.numel(), [&](int64_t b, int64_t e) {
        for (int64_t i = b; i < e; ++i) gx[i] = pg[i] * d(i);
    });
}

}  // namespace detail
}  // namespace sparsepose
