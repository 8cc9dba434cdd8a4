#pragma once
// Layer normalisation of one row, optionally of a residual sum (the post-norm transformer's
// norm(x + sublayer(x))), as PyTorch's nn.LayerNorm over the last dim.
//
// Shapes: in [C], residual [C] or null, weight [C] or null, bias [C] or null  ->  out [C]
//   x    = in + residual
//   mean = sum_j x_j / C,  var = sum_j (x_j - mean)^2 / C      (biased, as PyTorch)
//   rstd = 1 / sqrt(var + eps),  xhat = (x - mean) rstd,  out = xhat * weight + bias
// xhat [C] and rstd (one value) are written when non-null (the training op saves them for backward).
// out may alias in or residual. Two passes over the row (mean, then variance of the centred values): no
// cancellation for rows with a large mean. Both sums are lane sums (lane_sum.hpp): 16 partial sums in a
// fixed order, not one chain of dependent additions.
// layer_norm_row_ref is the same formula in double precision, the oracle of tests/test_core_kernels.cpp.
#include <cmath>
#include <cstdint>

#include "lane_sum.hpp"

namespace sparsepose::kernels {

template <class T>
void layer_norm_row(int64_t C, const T* in, const T* residual, const T* weight, const T* bias, T eps, T* out,
                    T* xhat = nullptr, T* rstd = nullptr) {
    const T invC = T(1) / T(C);
    if (residual)
        for (int64_t j = 0; j < C; ++j) out[j] = in[j] + residual[j];  // out holds x from here on
    else if (out != in)
        for (int64_t j = 0; j < C; ++j) out[j] = in[j];
    const T m = lane_sum<T>(C, [out](int64_t j) { return out[j]; }) * invC;
    const T v = lane_sum<T>(C, [out, m](int64_t j) { return (out[j] - m) * (out[j] - m); }) * invC;
    const T s = T(1) / std::sqrt(v + eps);
    if (rstd) *rstd = s;
    if (xhat)
        for (int64_t j = 0; j < C; ++j) xhat[j] = (out[j] - m) * s;
    if (weight && bias)
        for (int64_t j = 0; j < C; ++j) out[j] = (out[j] - m) * s * weight[j] + bias[j];
    else if (weight)
        for (int64_t j = 0; j < C; ++j) out[j] = (out[j] - m) * s * weight[j];
    else if (bias)
        for (int64_t j = 0; j < C; ++j) out[j] = (out[j] - m) * s + bias[j];
    else
        for (int64_t j = 0; j < C; ++j) out[j] = (out[j] - m) * s;
}

template <class T>
void layer_norm_row_ref(int64_t C, const T* in, const T* residual, const T* weight, const T* bias, T eps, T* out) {
    double m = 0, v = 0;
    for (int64_t j = 0; j < C; ++j) m += double(in[j]) + (residual ? double(residual[j]) : 0.0);
    m /= double(C);
    for (int64_t j = 0; j < C; ++j) {
        const double d = double(in[j]) + (residual ? double(residual[j]) : 0.0) - m;
        v += d * d;
    }
    v /= double(C);
    const double s = 1.0 / std::sqrt(v + double(eps));
    for (int64_t j = 0; j < C; ++j) {
        double y = (double(in[j]) + (residual ? double(residual[j]) : 0.0) - m) * s;
        if (weight) y *= double(weight[j]);
        if (bias) y += double(bias[j]);
        out[j] = T(y);
    }
}

}  // namespace sparsepose::kernels
