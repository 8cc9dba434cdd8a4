#pragma once
// Fused layer normalisation over the last dim (PyTorch nn.LayerNorm / F.layer_norm with one
// normalized dim), with a hand-written backward.
//
// Shapes: x: [..., C]  weight: [C] (optional)  bias: [C] (optional)  ->  out: [..., C]
//   mean = sum_j x_j / C,  var = sum_j (x_j - mean)^2 / C   (biased, as PyTorch)
//   rstd = 1 / sqrt(var + eps),  xhat = (x - mean) rstd,  out = xhat * weight + bias
// Pass an undefined Var (Var<T>()) for weight and/or bias to leave that part of the affine map out.
// Backward per row (dxhat = g * weight, or g without weight):
//   gx += rstd * (dxhat - mean_j(dxhat) - xhat * mean_j(dxhat * xhat))
//   gweight += sum over rows of g * xhat,  gbias += sum over rows of g
// Saved for backward: xhat [R, C] and rstd [R]. The forward is kernels::layer_norm_row (core/kernels/).
// Threads: the forward and gx split rows across threads, gweight / gbias split columns (each column
// summed over all rows by one thread in row order), above kParallelElements elements; every sum has a
// fixed order, so results do not depend on the thread count.
#include <cmath>

#include "../kernels/lane_sum.hpp"
#include "../kernels/layer_norm.hpp"
#include "../tape.hpp"
#include "elementwise.hpp"

namespace sparsepose {

// op: layer_norm
template <class T>
Var<T> layer_norm(const Var<T>& x, const Var<T>& weight, const Var<T>& bias, detail::same_t<T> eps = T(1e-5)) {
    if (x.rank() < 1) fail("layer_norm: needs x [..., C], got a scalar ", x.shape().str());
    const int64_t C = x.dim(-1), R = x.value().rows();
    if (C == 0) fail("layer_norm: the last dim of x ", x.shape().str(), " is empty");
    const bool has_w = weight.defined(), has_b = bias.defined();
    if (has_w && (weight.rank() != 1 || weight.dim(0) != C))
        fail("layer_norm: weight must be [", C, "] for x ", x.shape().str(), ", got ", weight.shape().str());
    if (has_b && (bias.rank() != 1 || bias.dim(0) != C))
        fail("layer_norm: bias must be [", C, "] for x ", x.shape().str(), ", got ", bias.shape().str());
    if (!(eps > T(0)) || !std::isfinite(eps)) fail("layer_norm: eps must be finite and > 0, got ", eps);

    // Every row of the three is written by layer_norm_row below.
    Tensor<T> out = Tensor<T>::uninitialized(x.shape());
    Tensor<T> xhat = Tensor<T>::uninitialized(Shape{R, C});
    Tensor<T> rstd = Tensor<T>::uninitialized(Shape{R});
    const T* px = x.value().data();
    const T* pw = has_w ? weight.value().data() : nullptr;
    const T* pb = has_b ? bias.value().data() : nullptr;
    T* po = out.data();
    T* ph = xhat.data();
    T* ps = rstd.data();
    detail::for_rows(R, C, [&](int64_t r0, int64_t r1) {
        for (int64_t r = r0; r < r1; ++r)
            kernels::layer_norm_row<T>(C, px + r * C, nullptr, pw, pb, eps, po + r * C, ph + r * C, ps + r);
    });

    bool record = needs_grad(x) || (has_w && needs_grad(weight)) || (has_b && needs_grad(bias));
    return make_result("layer_norm", std::move(out), record,
                       [x, weight, bias, xhat, rstd, R, C, has_w, has_b](const Tensor<T>& g) {
        const T* pg = g.data();
        const T* ph = xhat.data();
        if (x.requires_grad()) {
            bool fresh = false;  // a new gradient buffer is written, an existing one added to
            T* gx = x.node()->grad_buffer_to_write(fresh).data();
            const T* pw = has_w ? weight.value().data() : nullptr;
            const T* ps = rstd.data();
            const T invC = T(1) / T(C);
            detail::for_rows(R, C, [&](int64_t r0, int64_t r1) {
                for (int64_t r = r0; r < r1; ++r) {
                    const T* gr = pg + r * C;
                    const T* hr = ph + r * C;
                    // d = g * weight (or g); lane sums (kernels/lane_sum.hpp), not one chain of additions
                    const T sum_d = pw ? kernels::lane_sum<T>(C, [&](int64_t j) { return gr[j] * pw[j]; })
                                       : kernels::lane_sum<T>(C, [&](int64_t j) { return gr[j]; });
                    const T sum_dh = pw ? kernels::lane_sum<T>(C, [&](int64_t j) { return gr[j] * pw[j] * hr[j]; })
                                        : kernels::lane_sum<T>(C, [&](int64_t j) { return gr[j] * hr[j]; });
                    const T md = sum_d * invC, mdh = sum_dh * invC, s = ps[r];
                    T* gxr = gx + r * C;
                    for (int64_t j = 0; j < C; ++j) {
                        const T d = pw ? gr[j] * pw[j] : gr[j];
                        const T v = s * (d - md - hr[j] * mdh);
                        gxr[j] = fresh ? v : gxr[j] + v;
                    }
                }
            });
        }
        T* gw = has_w && weight.requires_grad() ? weight.node()->grad_buffer().data() : nullptr;
        T* gb = has_b && bias.requires_grad() ? bias.node()->grad_buffer().data() : nullptr;
        if (gw || gb) {
            detail::for_chunks(C, R * C, [&](int64_t c0, int64_t c1) {
                for (int64_t r = 0; r < R; ++r) {
                    const T* gr = pg + r * C;
                    const T* hr = ph + r * C;
                    if (gw)
                        for (int64_t j = c0; j < c1; ++j) gw[j] += gr[j] * hr[j];
                    if (gb)
                        for (int64_t j = c0; j < c1; ++j) gb[j] += gr[j];
                }
            });
        }
    });
}

// No affine map: out = xhat.
template <class T>
Var<T> layer_norm(const Var<T>& x, detail::same_t<T> eps = T(1e-5)) {
    return layer_norm(x, Var<T>(), Var<T>(), eps);
}

}  // namespace sparsepose
