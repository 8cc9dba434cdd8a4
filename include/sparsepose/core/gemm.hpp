#pragma once
// GEMM: C = alpha * op(A) * op(B) + beta * C, all row-major.
//
// Shapes:  op(A): [M, K]   op(B): [K, N]   C: [M, N]
//          A is stored [M, K] (lda >= K) or, when trans_a, [K, M] (lda >= M); likewise B.
// gemm_ref is the plain triple loop (the test oracle and what a student reads);
// gemm is the fast path (Eigen's blocked kernel, split across threads).
// Contract: C must not alias A or B. beta == 0 ignores C's old contents (NaN in C does not propagate).
#include <cstdint>

#include "parallel.hpp"
#include "tensor.hpp"

namespace sparsepose {

template <class T>
void gemm_ref(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, T alpha, const T* A, int64_t lda,
              const T* B, int64_t ldb, T beta, T* C, int64_t ldc) {
    for (int64_t i = 0; i < M; ++i)
        for (int64_t j = 0; j < N; ++j) {
            T acc = 0;
            for (int64_t k = 0; k < K; ++k) {
                T a = trans_a ? A[k * lda + i] : A[i * lda + k];
                T b = trans_b ? B[j * ldb + k] : B[k * ldb + j];
                acc += a * b;
            }
            T& c = C[i * ldc + j];
            c = alpha * acc + (beta == T(0) ? T(0) : beta * c);
        }
}

namespace detail {
template <class T>
using StridedMap = Eigen::Map<RowMatrix<T>, Eigen::Unaligned, Eigen::OuterStride<>>;
template <class T>
using ConstStridedMap = Eigen::Map<const RowMatrix<T>, Eigen::Unaligned, Eigen::OuterStride<>>;

// One serial block of columns [n0, n0 + nn) of C.
template <class T>
void gemm_block(bool trans_a, bool trans_b, int64_t M, int64_t n0, int64_t nn, int64_t K, T alpha, const T* A,
                int64_t lda, const T* B, int64_t ldb, T beta, T* C, int64_t ldc) {
    using Eigen::OuterStride;
    StridedMap<T> c(C + n0, M, nn, OuterStride<>(ldc));
    auto run = [&](const auto& a) {
        if (!trans_b) {
            ConstStridedMap<T> b(B + n0, K, nn, OuterStride<>(ldb));
            if (beta == T(0))
                c.noalias() = alpha * (a * b);
            else {
                c *= beta;
                c.noalias() += alpha * (a * b);
            }
        } else {
            ConstStridedMap<T> b(B + n0 * ldb, nn, K, OuterStride<>(ldb));
            if (beta == T(0))
                c.noalias() = alpha * (a * b.transpose());
            else {
                c *= beta;
                c.noalias() += alpha * (a * b.transpose());
            }
        }
    };
    if (!trans_a)
        run(ConstStridedMap<T>(A, M, K, OuterStride<>(lda)));
    else
        run(ConstStridedMap<T>(A, K, M, OuterStride<>(lda)).transpose());
}
}  // namespace detail

template <class T>
void gemm(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, T alpha, const T* A, int64_t lda, const T* B,
          int64_t ldb, T beta, T* C, int64_t ldc) {
    if (M == 0 || N == 0) return;
    if (K == 0) {
        for (int64_t i = 0; i < M; ++i)
            for (int64_t j = 0; j < N; ++j) C[i * ldc + j] = beta == T(0) ? T(0) : beta * C[i * ldc + j];
        return;
    }
    detail::gemm_block(trans_a, trans_b, M, 0, N, K, alpha, A, lda, B, ldb, beta, C, ldc);
}

}  // namespace sparsepose
