#pragma once
// Attention of ONE query over L keys that are linear projections of the layer's inputs, computed without
// forming the keys and values: the runtime's last encoder layer, whose only output read is the latent
// token's (runtime/pipeline.hpp). Forming k and v of all L tokens is a [L, D] x [D, 2 dh] product per head;
// this reads the same weights once as two matrix-vector products instead (at paper size, L = 61, D = 512,
// dh = 128: 0.19 M multiply-adds per head against 8.0 M).
//
// Shapes: q [dh] (the head's projected query)      X [L, D] (row stride ldx): the layer's inputs
//         Wk, Wv [dh, D] (row stride ldw): the head's key and value rows of in_proj_weight
//         bk, bv [dh] or null                       -> out [dh]
//         scratch: u [D], z [D], P [L] (P holds the attention weights on return)
//   k_j = Wk x_j + bk,  v_j = Wv x_j + bv                                  (never formed)
//   s_j = scale (q . k_j) = scale (x_j . u + q . bk),   u = Wk^T q       [D]
//   P = softmax(s)                                                         (softmax.hpp)
//   out = sum_j P_j v_j = Wv z + bv,                    z = X^T P        [D]  (sum_j P_j = 1)
// The same attention as attention_head (attention.hpp) on the formed k and v, up to float rounding (the
// sums are taken in another order). The products are Eigen's GEMV on maps (allocation-free): gemv.hpp for
// X u and Wv z, the transposed two (Wk^T q, X^T P) written here as in attention_head's one-query case.
// projected_attention_ref: k and v formed, then the attention, in double (the test oracle).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "gemv.hpp"
#include "softmax.hpp"

namespace sparsepose::kernels {

inline void projected_attention(int64_t L, int64_t D, int64_t dh, float scale, const float* q, const float* X,
                                int64_t ldx, const float* Wk, const float* bk, const float* Wv, const float* bv,
                                int64_t ldw, float* out, float* u, float* z, float* P) {
    using Vec = Eigen::Matrix<float, Eigen::Dynamic, 1>;
    using Rows = Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>,
                            Eigen::Unaligned, Eigen::OuterStride<>>;
    const Rows x(X, L, D, Eigen::OuterStride<>(ldx)), wk(Wk, dh, D, Eigen::OuterStride<>(ldw));
    const Eigen::Map<const Vec> qv(q, dh);
    Eigen::Map<Vec> pv(P, L);
    Eigen::Map<Vec>(u, D).noalias() = wk.transpose() * qv;    // u = Wk^T q
    const float qbk = bk ? qv.dot(Eigen::Map<const Vec>(bk, dh)) : 0.0f;
    gemv(L, D, X, ldx, u, nullptr, false, P);                 // x_j . u
    pv = ((pv.array() + qbk) * scale).matrix();               // s_j
    softmax_row(L, P);
    Eigen::Map<Vec>(z, D).noalias() = x.transpose() * pv;     // z = sum_j P_j x_j
    gemv(dh, D, Wv, ldw, z, bv, false, out);                  // Wv z + bv
}

inline void projected_attention_ref(int64_t L, int64_t D, int64_t dh, float scale, const float* q, const float* X,
                                    int64_t ldx, const float* Wk, const float* bk, const float* Wv, const float* bv,
                                    int64_t ldw, float* out) {
    std::vector<double> k(static_cast<size_t>(L * dh)), v(static_cast<size_t>(L * dh)), p(static_cast<size_t>(L));
    for (int64_t j = 0; j < L; ++j)
        for (int64_t o = 0; o < dh; ++o) {
            double sk = bk ? bk[o] : 0.0, sv = bv ? bv[o] : 0.0;
            for (int64_t i = 0; i < D; ++i) {
                sk += double(Wk[o * ldw + i]) * double(X[j * ldx + i]);
                sv += double(Wv[o * ldw + i]) * double(X[j * ldx + i]);
            }
            k[size_t(j * dh + o)] = sk;
            v[size_t(j * dh + o)] = sv;
        }
    double m = -1e300, sum = 0;
    for (int64_t j = 0; j < L; ++j) {
        double s = 0;
        for (int64_t o = 0; o < dh; ++o) s += double(q[o]) * k[size_t(j * dh + o)];
        p[size_t(j)] = double(scale) * s;
        m = std::max(m, p[size_t(j)]);
    }
    for (int64_t j = 0; j < L; ++j) sum += (p[size_t(j)] = std::exp(p[size_t(j)] - m));
    for (int64_t o = 0; o < dh; ++o) {
        double acc = 0;
        for (int64_t j = 0; j < L; ++j) acc += p[size_t(j)] / sum * v[size_t(j * dh + o)];
        out[o] = float(acc);
    }
}

}  // namespace sparsepose::kernels
