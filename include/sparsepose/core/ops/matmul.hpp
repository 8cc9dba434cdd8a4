#pragma once
// Matrix products: matmul (2-D), bmm (batched, leading dims), linear (fused GEMM + bias, PyTorch layout).
#include "../gemm.hpp"
#include "../tape.hpp"

namespace sparsepose {

// op: matmul
// a: [M, K]  b: [K, N]  ->  out: [M, N]
// Backward: da += g b^T, db += a^T g.
template <class T>
Var<T> matmul(const Var<T>& a, const Var<T>& b) {
    if (a.rank() != 2 || b.rank() != 2 || a.dim(1) != b.dim(0))
        fail("matmul: needs a [M, K] and b [K, N], got a ", a.shape().str(), " and b ", b.shape().str());
    const int64_t M = a.dim(0), K = a.dim(1), N = b.dim(1);
    Tensor<T> out = Tensor<T>::uninitialized(Shape{M, N});  // gemm with beta 0 writes all of it
    gemm<T>(false, false, M, N, K, T(1), a.value().data(), K, b.value().data(), N, T(0), out.data(), N);
    return make_result("matmul", std::move(out), needs_grad(a, b), [a, b, M, N, K](const Tensor<T>& g) {
        bool fresh = false;  // a new gradient buffer is written (beta 0), an existing one added to
        if (a.requires_grad()) {
            T* ga = a.node()->grad_buffer_to_write(fresh).data();
            gemm<T>(false, true, M, K, N, T(1), g.data(), N, b.value().data(), N, fresh ? T(0) : T(1), ga, K);
        }
        if (b.requires_grad()) {
            T* gb = b.node()->grad_buffer_to_write(fresh).data();
            gemm<T>(true, false, K, N, M, T(1), a.value().data(), K, g.data(), N, fresh ? T(0) : T(1), gb, N);
        }
    });
}

// op: bmm
// a: [..., M, K]  b: [..., K, N] (same leading dims)  ->  out: [..., M, N]
template <class T>
Var<T> bmm(const Var<T>& a, const Var<T>& b) {
    const Shape& sa = a.shape();
    const Shape& sb = b.shape();
    bool ok = sa.rank() >= 3 && sa.rank() == sb.rank() && sa[-1] == sb[-2];
    for (int i = 0; ok && i < sa.rank() - 2; ++i) ok = sa[i] == sb[i];
    if (!ok)
        fail("bmm: needs a [..., M, K] and b [..., K, N] with equal leading dims, got a ", sa.str(), " and b ",
             sb.str());
    const int64_t M = sa[-2], K = sa[-1], N = sb[-1];
    const int64_t batch = sa.prod(0, sa.rank() - 2);
    Shape so = sa.with(-1, N);
    Tensor<T> out = Tensor<T>::uninitialized(so);  // gemm with beta 0 writes all of it
    for (int64_t i = 0; i < batch; ++i)
        gemm<T>(false, false, M, N, K, T(1), a.value().data() + i * M * K, K, b.value().data() + i * K * N, N, T(0),
                out.data() + i * M * N, N);
    return make_result("bmm", std::move(out), needs_grad(a, b), [a, b, M, N, K, batch](const Tensor<T>& g) {
        // A new gradient buffer is written (beta 0: the batch slices cover all of it), an existing one added to.
        bool fresh_a = false, fresh_b = false;
        T* ga = a.requires_grad() ? a.node()->grad_buffer_to_write(fresh_a).data() : nullptr;
        T* gb = b.requires_grad() ? b.node()->grad_buffer_to_write(fresh_b).data() : nullptr;
        for (int64_t i = 0; i < batch; ++i) {
            if (ga)
                gemm<T>(false, true, M, K, N, T(1), g.data() + i * M * N, N, b.value().data() + i * K * N, N,
                        fresh_a ? T(0) : T(1), ga + i * M * K, K);
            if (gb)
                gemm<T>(true, false, K, N, M, T(1), a.value().data() + i * M * K, K, g.data() + i * M * N, N,
                        fresh_b ? T(0) : T(1), gb + i * K * N, N);
        }
    });
}

// op: linear
// x: [..., I]  weight: [O, I] (PyTorch layout)  bias: [O] (optional: pass an undefined Var)  ->  out: [..., O]
// out = x W^T + b. Backward: dx += g W, dW += g^T x, db += column sums of g.
template <class T>
Var<T> linear(const Var<T>& x, const Var<T>& weight, const Var<T>& bias = Var<T>()) {
    if (x.rank() < 1 || weight.rank() != 2 || x.dim(-1) != weight.dim(1))
        fail("linear: needs x [..., I] and weight [O, I], got x ", x.shape().str(), " and weight ",
             weight.shape().str());
    const int64_t O = weight.dim(0), I = weight.dim(1);
    const bool has_bias = bias.defined();
    if (has_bias && (bias.rank() != 1 || bias.dim(0) != O))
        fail("linear: bias must be [", O, "] for weight ", weight.shape().str(), ", got ", bias.shape().str());
    const int64_t rows = x.numel() / std::max<int64_t>(I, 1);
    Tensor<T> out = Tensor<T>::uninitialized(x.shape().with(-1, O));  // gemm_nt_bias writes all of it
    gemm_nt_bias<T>(rows, O, I, x.value().data(), I, weight.value().data(), I, has_bias ? bias.value().data() : nullptr,
                    out.data(), O);
    bool record = has_bias ? needs_grad(x, weight, bias) : needs_grad(x, weight);
    return make_result("linear", std::move(out), record, [x, weight, bias, rows, O, I, has_bias](const Tensor<T>& g) {
        if (x.requires_grad()) {
            bool fresh = false;  // a new gradient buffer is written (beta 0), an existing one added to
            T* gx = x.node()->grad_buffer_to_write(fresh).data();
            gemm<T>(false, false, rows, I, O, T(1), g.data(), O, weight.value().data(), I, fresh ? T(0) : T(1), gx, I);
        }
        if (weight.requires_grad())
            gemm<T>(true, false, O, I, rows, T(1), g.data(), O, x.value().data(), I, T(1),
                    weight.node()->grad_buffer().data(), I);
        if (has_bias && bias.requires_grad()) {
            Eigen::Map<Eigen::Matrix<T, 1, Eigen::Dynamic>> db(bias.node()->grad_buffer().data(), O);
            db += ConstMatrixMap<T>(g.data(), rows, O).colwise().sum();
        }
    });
}

}  // namespace sparsepose
