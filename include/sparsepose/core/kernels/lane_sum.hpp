#pragma once
// Sums (and maxima) of a row's terms in kSumLanes independent partial results, the reduction under the
// layer norm and softmax rows.
//
// Shapes: term(j) for j in [0, n)  ->  one value
//   lane k (k < 16) takes the terms j = k, k + 16, k + 32, ...; the 16 lanes are then combined in a fixed
//   tree (lane k with lane k + 8, then k + 4, k + 2, k + 1).
// Why: a plain `s += x[j]` is one chain of dependent additions (about 4 cycles each), 2000 cycles for a
// 512-wide row, and without -ffast-math the compiler may not reorder it. Sixteen lanes are one AVX-512
// register (two AVX2 ones): the same sum in a few dozen additions. The order is written here, so every build
// and thread count gives the same result (up to the compiler's FMA contraction of the terms themselves).
// lane_sum_ref: the plain sum in double, the test oracle. lane_max needs no reference: a maximum does not
// depend on the order (NaN is the callers' to reject).
#include <cstdint>

namespace sparsepose::kernels {

inline constexpr int64_t kSumLanes = 16;

// The fixed tree that combines the kSumLanes partial sums (lane k with lane k + 8, then k + 4, k + 2, k + 1);
// for callers that fill the lanes themselves in lane_sum's order (softmax.hpp's blocks of exps).
template <class T>
T lane_combine(T (&acc)[kSumLanes]) {
    for (int64_t w = kSumLanes / 2; w >= 1; w /= 2)
        for (int64_t k = 0; k < w; ++k) acc[k] += acc[k + w];
    return acc[0];
}

template <class T, class Term>
T lane_sum(int64_t n, Term&& term) {
    T acc[kSumLanes] = {};
    int64_t j = 0;
    for (; j + kSumLanes <= n; j += kSumLanes)
        for (int64_t k = 0; k < kSumLanes; ++k) acc[k] += term(j + k);
    for (int64_t k = 0; j + k < n; ++k) acc[k] += term(j + k);
    return lane_combine(acc);
}

template <class T, class Term>
T lane_max(int64_t n, T init, Term&& term) {
    T acc[kSumLanes];
    for (int64_t k = 0; k < kSumLanes; ++k) acc[k] = init;
    int64_t j = 0;
    for (; j + kSumLanes <= n; j += kSumLanes)
        for (int64_t k = 0; k < kSumLanes; ++k) {
            const T x = term(j + k);
            acc[k] = x > acc[k] ? x : acc[k];
        }
    for (int64_t k = 0; j + k < n; ++k) {
        const T x = term(j + k);
        acc[k] = x > acc[k] ? x : acc[k];
    }
    for (int64_t w = kSumLanes / 2; w >= 1; w /= 2)
        for (int64_t k = 0; k < w; ++k) acc[k] = acc[k + w] > acc[k] ? acc[k + w] : acc[k];
    return acc[0];
}

template <class Term>
double lane_sum_ref(int64_t n, Term&& term) {
    double s = 0;
    for (int64_t j = 0; j < n; ++j) s += double(term(j));
    return s;
}

}  // namespace sparsepose::kernels
