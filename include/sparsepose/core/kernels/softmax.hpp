#pragma once
// Softmax of one row of scores, with masked entries: the kernel under the softmax op, the attention op
// (training path) and the runtime's attention.
//
// Shapes: s [n] (in place)
//   softmax_row:      s_j = exp(s_j - max) / sum_k exp(s_k - max); an entry equal to -inf is a masked
//                     key and gets exactly 0. A row that is entirely -inf gets all zeros and the call
//                     returns false (Note [fully masked rows] in nn/attention_op.hpp); else true.
//   log_softmax_row:  s_j = (s_j - max) - log(sum_k exp(s_k - max)) (no masking; the op validates rows).
// The maximum is subtracted first so every exp() is in (0, 1]. softmax_row's exp is Eigen's vectorised one
// (measured within 4 ulp of std::exp on [-87, 0] with AVX-512, 1 ulp with SSE; below -87 both are under
// 2e-38); the max and the sum are lane reductions (lane_sum.hpp). NaN / +inf are the caller's to reject (the
// ops do, naming the row). softmax_row_ref / log_softmax_row_ref: the same in double precision.
#include <cmath>
#include <cstdint>
#include <limits>

#include <Eigen/Core>

#include "lane_sum.hpp"

namespace sparsepose::kernels {

template <class T>
bool softmax_row(int64_t n, T* s) {
    const T neg_inf = -std::numeric_limits<T>::infinity();
    const T m = lane_max<T>(n, neg_inf, [s](int64_t j) { return s[j]; });
    if (m == neg_inf) {
        for (int64_t j = 0; j < n; ++j) s[j] = T(0);
        return false;
    }
    using Row = Eigen::Map<Eigen::Array<T, Eigen::Dynamic, 1>>;
    Row row(s, n);
    row = (row == neg_inf).select(T(0), (row - m).exp());  // Eigen's vectorised exp; a masked key exactly 0
    const T inv = T(1) / lane_sum<T>(n, [s](int64_t j) { return s[j]; });
    for (int64_t j = 0; j < n; ++j) s[j] *= inv;
    return true;
}

template <class T>
void log_softmax_row(int64_t n, T* s) {
    const T m = lane_max<T>(n, -std::numeric_limits<T>::infinity(), [s](int64_t j) { return s[j]; });
    using Row = Eigen::Map<Eigen::Array<T, Eigen::Dynamic, 1>>;
    Row row(s, n);
    const T ls = std::log(lane_sum<T>(n, [s, m](int64_t j) { return std::exp(s[j] - m); }));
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
