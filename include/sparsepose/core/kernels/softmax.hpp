#pragma once
// Softmax of one row of scores, with masked entries: the kernel under the softmax op, the attention op
// (training path) and the runtime's attention.
//
// Shapes: s [n] (in place)
//   softmax_row:      s_j = exp(s_j - max) / sum_k exp(s_k - max); an entry equal to -inf is a masked
//                     key and gets exactly 0. A row that is entirely -inf gets all zeros and the call
//                     returns false (Note [fully masked rows] in nn/attention_op.hpp); else true.
//   log_softmax_row:  s_j = (s_j - max) - log(sum_k exp(s_k - max)) (no masking; the op validates rows).
// The maximum is subtracted first so every exp() is in (0, 1]. NaN / +inf are the caller's to reject (the
// ops do, naming the row). softmax_row_ref / log_softmax_row_ref: the same in double precision.
#include <cmath>
#include <cstdint>
#include <limits>

namespace sparsepose::kernels {

template <class T>
bool softmax_row(int64_t n, T* s) {
    const T neg_inf = -std::numeric_limits<T>::infinity();
    T m = neg_inf;
    for (int64_t j = 0; j < n; ++j) m = s[j] > m ? s[j] : m;
    if (m == neg_inf) {
        for (int64_t j = 0; j < n; ++j) s[j] = T(0);
        return false;
    }
    T sum = 0;
    for (int64_t j = 0; j < n; ++j) {
        const T e = s[j] == neg_inf ? T(0) : std::exp(s[j] - m);
        s[j] = e;
        sum += e;
    }
    const T inv = T(1) / sum;
    for (int64_t j = 0; j < n; ++j) s[j] *= inv;
    return true;
}

template <class T>
void log_softmax_row(int64_t n, T* s) {
    T m = -std::numeric_limits<T>::infinity();
    for (int64_t j = 0; j < n; ++j) m = s[j] > m ? s[j] : m;
    T sum = 0;
    for (int64_t j = 0; j < n; ++j) sum += std::exp(s[j] - m);
    const T ls = std::log(sum);  // (x - m) - log s: no cancellation against a large m
    for (int64_t j = 0; j < n; ++j) s[j] = (s[j] - m) - ls;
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
