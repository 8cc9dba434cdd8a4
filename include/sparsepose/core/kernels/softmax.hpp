#pragma once
// Softmax of one row of scores, with masked entries: the kernel under the softmax op, the attention op
// (training path) and the runtime's attention.
//
// Shapes: s [n] (in place)
//   softmax_row:      s_j = exp(s_j - max) / sum_k exp(s_k - max); an entry equal to -inf is a masked
//                     key and gets exactly 0. A row that is entirely -inf gets all zeros and the call
//                     returns false (Note [fully masked rows] in nn/attention_op.hpp); else true.
//   log_softmax_row:  s_j = (s_j - max) - log(sum_k exp(s_k - max)) (no masking; the op validates rows).
// The maximum is subtracted first so every exp() is in (0, 1]. Both rows take Eigen's vectorised exp, in
// blocks of 16 (detail::exp_block; measured within 4 ulp of std::exp on [-87, 0] with AVX-512, 1 ulp with
// SSE; below -87 both are under 2e-38); the max and the sum are lane reductions (lane_sum.hpp). NaN / +inf are the caller's to reject (the
// ops do, naming the row). softmax_row_ref / log_softmax_row_ref: the same in double precision.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>

#include <Eigen/Core>

#include "lane_sum.hpp"

namespace sparsepose::kernels {

namespace detail {
// exp(s[k] - m) for k < c (c <= kSumLanes) as one fixed-size block, so every entry takes Eigen's packet exp
// (a dynamic-size select evaluates its exp one scalar libm call at a time, and a dynamic map's tail
// elements take the scalar exp: 2-3 % of the paper-size frame, and values that depended on the position).
template <class T>
Eigen::Array<T, kSumLanes, 1> exp_block(const T* s, int64_t c, T m) {
    Eigen::Array<T, kSumLanes, 1> x = Eigen::Array<T, kSumLanes, 1>::Zero();
    for (int64_t k = 0; k < c; ++k) x[k] = s[k] - m;
    return x.exp();
}
}  // namespace detail

template <class T>
bool softmax_row(int64_t n, T* s) {
    const T neg_inf = -std::numeric_limits<T>::infinity();
    const T m = lane_max<T>(n, neg_inf, [s](int64_t j) { return s[j]; });
    if (m == neg_inf) {
        for (int64_t j = 0; j < n; ++j) s[j] = T(0);
        return false;
    }
    // A masked key is set to exactly 0 after its exp (the packet exp of -inf is 0 with AVX-512, 3e-39 with SSE).
    for (int64_t j0 = 0; j0 < n; j0 += kSumLanes) {
        const int64_t c = std::min<int64_t>(kSumLanes, n - j0);
        const Eigen::Array<T, kSumLanes, 1> e = detail::exp_block(s + j0, c, m);
        for (int64_t k = 0; k < c; ++k) s[j0 + k] = s[j0 + k] == neg_inf ? T(0) : e[k];
    }
    const T inv = T(1) / lane_sum<T>(n, [s](int64_t j) { return s[j]; });
    for (int64_t j = 0; j < n; ++j) s[j] *= inv;
    return true;
}

template <class T>
void log_softmax_row(int64_t n, T* s) {
    const T m = lane_max<T>(n, -std::numeric_limits<T>::infinity(), [s](int64_t j) { return s[j]; });
    // sum_j exp(s_j - m) in lane_sum's lanes (block b's entry k goes to lane k), the exps in packets
    T acc[kSumLanes] = {};
    for (int64_t j0 = 0; j0 < n; j0 += kSumLanes) {
        const int64_t c = std::min<int64_t>(kSumLanes, n - j0);
        const Eigen::Array<T, kSumLanes, 1> e = detail::exp_block(s + j0, c, m);
        for (int64_t k = 0; k < c; ++k) acc[k] += e[k];
    }
    const T ls = std::log(lane_combine(acc));
    using Row = Eigen::Map<Eigen::Array<T, Eigen::Dynamic, 1>>;
    Row row(s, n);
    row = (row - m) - ls;  // (x - m) - log s: no cancellation against a large m
}

template <class T>
bool softmax_row_ref(int64_t n, T* s) {
    bool any = false;
    double m = -std::numeric_limits<double>::infinity(), sum = 0;
    for (int64_t j = 0; j < n; ++j)
        if (s[j] != -std::numeric_limits<T>::infinity()) {
            any = true;
            m = std::max(m, double(s[j]));
        }
    if (!any) {
        for (int64_t j = 0; j < n; ++j) s[j] = T(0);
        return false;
    }
    for (int64_t j = 0; j < n; ++j)
        if (s[j] != -std::numeric_limits<T>::infinity()) sum += std::exp(double(s[j]) - m);
    for (int64_t j = 0; j < n; ++j)
        s[j] = s[j] == -std::numeric_limits<T>::infinity() ? T(0) : T(std::exp(double(s[j]) - m) / sum);
    return true;
}

template <class T>
void log_softmax_row_ref(int64_t n, T* s) {
    double m = -std::numeric_limits<double>::infinity(), sum = 0;
    for (int64_t j = 0; j < n; ++j) m = std::max(m, double(s[j]));
    for (int64_t j = 0; j < n; ++j) sum += std::exp(double(s[j]) - m);
    for (int64_t j = 0; j < n; ++j) s[j] = T(double(s[j]) - m - std::log(sum));
}

}  // namespace sparsepose::kernels
