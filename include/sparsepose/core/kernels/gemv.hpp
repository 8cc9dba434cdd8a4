#pragma once
// GEMV on an unpacked row-major matrix: y = W x (+ bias) (+ y when accumulate).
//
// Shapes: W [n, k] row-major with row stride ldw, x [k], bias [n] or null -> y [n]
// Eigen's GEMV directly on maps (gemm's one-row path builds strided-map products that heap-allocate a
// temporary per call; this form does not, which the zero-allocation tests check). For pre-packed weights
// the same product is gemm_packed with M = 1 (packed_gemm.hpp). gemv_ref: the plain loop in double.
#include <cstdint>

#include <Eigen/Core>

namespace sparsepose::kernels {

inline void gemv(int64_t n, int64_t k, const float* W, int64_t ldw, const float* x, const float* bias, bool accumulate,
                 float* y) {
    using Vec = Eigen::Matrix<float, Eigen::Dynamic, 1>;
    using Rows = Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>, Eigen::Unaligned,
                            Eigen::OuterStride<>>;
    Eigen::Map<Vec> out(y, n);
    const Rows w(W, n, k, Eigen::OuterStride<>(ldw));
    if (accumulate)
        out.noalias() += w * Eigen::Map<const Vec>(x, k);
    else
        out.noalias() = w * Eigen::Map<const Vec>(x, k);
    if (bias) out += Eigen::Map<const Vec>(bias, n);
}

inline void gemv_ref(int64_t n, int64_t k, const float* W, int64_t ldw, const float* x, const float* bias,
                     bool accumulate, float* y) {
    for (int64_t i = 0; i < n; ++i) {
        double acc = accumulate ? double(y[i]) : 0.0;
        for (int64_t j = 0; j < k; ++j) acc += double(W[i * ldw + j]) * double(x[j]);
        if (bias) acc += double(bias[i]);
        y[i] = float(acc);
    }
}

}  // namespace sparsepose::kernels
