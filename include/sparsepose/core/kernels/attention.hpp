#pragma once
// Scaled dot-product attention of ONE head: M queries over L keys (the runtime's encoder layers: M = L
// for a full layer, M = 1 for the last layer, whose only output read is the latent token's).
//
// Shapes: q [M, dh] (row stride ldq), k [L, dh] (ldk), v [L, dh] (ldv)  ->  out [M, dh] (ldo)
//         P [M, L] scratch (contiguous): the attention weights, left there on return
//         workspace: null, or attention_workspace_floats(M, L, dh) floats of scratch for the two products
//                    (their packed op(B)); null uses the calling thread's buffer, grown on first use
//   P = softmax over each row of (scale * q k^T)      (scale = 1 / sqrt(dh) for the usual attention)
//   out = P v
// Heads packed along the features (PyTorch's layout) are one call per head with the pointers offset by
// h * dh and the full row strides. Masks are the training op's business (nn/attention_op.hpp sets masked
// scores to -inf before the same softmax_row); the runtime's windows are never masked.
// The products: core/gemm.hpp for M > 1, Eigen's GEMV on maps for M = 1 (allocation-free).
// attention_head_ref: the plain loops in double (the test oracle).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "../gemm.hpp"
#include "softmax.hpp"

namespace sparsepose::kernels {

// Floats of the workspace attention_head takes (the larger of its two products' gemm_workspace_floats).
inline int64_t attention_workspace_floats(int64_t M, int64_t L, int64_t dh) {
    if (M == 1) return 0;
    return std::max(gemm_workspace_floats(false, M, L, dh), gemm_workspace_floats(false, M, dh, L));
}

inline void attention_head(int64_t M, int64_t L, int64_t dh, float scale, const float* q, int64_t ldq, const float* k,
                           int64_t ldk, const float* v, int64_t ldv, float* out, int64_t ldo, float* P,
                           float* workspace = nullptr) {
    if (M == 1) {
        using Vec = Eigen::Matrix<float, Eigen::Dynamic, 1>;
        using Rows = Eigen::Map<const RowMatrix<float>, Eigen::Unaligned, Eigen::OuterStride<>>;
        const Rows K(k, L, dh, Eigen::OuterStride<>(ldk)), V(v, L, dh, Eigen::OuterStride<>(ldv));
        Eigen::Map<Vec>(P, L).noalias() = scale * (K * Eigen::Map<const Vec>(q, dh));
        softmax_row(L, P);
        Eigen::Map<Vec>(out, dh).noalias() = V.transpose() * Eigen::Map<const Vec>(P, L);
        return;
    }
    gemm<float>(false, true, M, L, dh, scale, q, ldq, k, ldk, 0.0f, P, L, workspace);
    for (int64_t i = 0; i < M; ++i) softmax_row(L, P + i * L);
    gemm<float>(false, false, M, dh, L, 1.0f, P, L, v, ldv, 0.0f, out, ldo, workspace);
}

inline void attention_head_ref(int64_t M, int64_t L, int64_t dh, float scale, const float* q, int64_t ldq,
                               const float* k, int64_t ldk, const float* v, int64_t ldv, float* out, int64_t ldo) {
    std::vector<double> p(static_cast<size_t>(L));
    for (int64_t i = 0; i < M; ++i) {
        double m = -1e300, sum = 0;
        for (int64_t j = 0; j < L; ++j) {
            double s = 0;
            for (int64_t d = 0; d < dh; ++d) s += double(q[i * ldq + d]) * double(k[j * ldk + d]);
            p[size_t(j)] = double(scale) * s;
            m = std::max(m, p[size_t(j)]);
        }
        for (int64_t j = 0; j < L; ++j) sum += (p[size_t(j)] = std::exp(p[size_t(j)] - m));
        for (int64_t d = 0; d < dh; ++d) {
            double o = 0;
            for (int64_t j = 0; j < L; ++j) o += p[size_t(j)] / sum * double(v[j * ldv + d]);
            out[i * ldo + d] = float(o);
        }
    }
}

}  // namespace sparsepose::kernels
