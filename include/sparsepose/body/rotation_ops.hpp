#pragma once
// Differentiable rotation ops (forward and backward side by side); the plain conversions they build on
// are in body/rotations.hpp, which also defines the 6D layouts.
//
// Shapes:
//   rot6d_to_matrix    x: [..., 6]                      -> R: [..., 3, 3]
//   matrix_to_rot6d    R: [..., 3, 3]                   -> x: [..., 6]
//   rotmat_mul         a: [..., 3, 3]  b: [..., 3, 3]   -> op(a) op(b): [..., 3, 3]
//                      (either operand may also be a single [3, 3], broadcast over the other's batch)
//   rotation_transpose R: [..., 3, 3]                   -> R^T: [..., 3, 3]
// All backward closures accumulate (+=) into the inputs' gradients.
#include <algorithm>

#include "../core/tape.hpp"
#include "parallel_frames.hpp"
#include "rotations.hpp"

namespace sparsepose::body {

namespace detail {
inline constexpr int64_t kRotationMinParallel = 2048;  // matrices per op before threads pay off

inline void check_rotation_shape(const char* op, const Shape& s) {
    if (s.rank() < 2 || s[-1] != 3 || s[-2] != 3) fail(op, ": needs [..., 3, 3] rotation matrices, got ", s.str());
}

// Gram-Schmidt forward for one 6D vector given as two columns a1, a2; writes M (columns b1 b2 b3).
// Backward: given gM (gradient w.r.t. M), accumulates into ga1, ga2.
//   b3 = b1 x b2:           gb1 += b2 x g3,  gb2 += g3 x b1
//   b2 = u / |u|:           gu = (gb2 - b2 (b2.gb2)) / |u|
//   u = a2 - (b1.a2) b1:    ga2 += gu - (b1.gu) b1,  gb1 += -(b1.a2) gu - (b1.gu) a2
//   b1 = a1 / |a1|:         ga1 += (gb1 - b1 (b1.gb1)) / |a1|
template <class T>
void gram_schmidt_backward(const Vec3<T>& a1, const Vec3<T>& a2, const Mat3<T>& gM, Vec3<T>& ga1, Vec3<T>& ga2) {
    const T n1 = a1.norm();
    const Vec3<T> b1 = a1 / n1;
    const T d = b1.dot(a2);
    const Vec3<T> u = a2 - d * b1;
    const T n2 = u.norm();
    const Vec3<T> b2 = u / n2;
    const Vec3<T> g3 = gM.col(2);
    Vec3<T> gb1 = gM.col(0) + b2.cross(g3);
    Vec3<T> gb2 = gM.col(1) + g3.cross(b1);
    const Vec3<T> gu = (gb2 - b2 * b2.dot(gb2)) / n2;
    const T b1gu = b1.dot(gu);
    ga2 += gu - b1gu * b1;
    gb1 += -d * gu - b1gu * a2;
    ga1 += (gb1 - b1 * b1.dot(gb1)) / n1;
}

// Reads the two Gram-Schmidt input columns of a 6D vector in `layout`.
template <class T>
void rot6d_columns_of(const T* x, Rot6dLayout layout, Vec3<T>& a1, Vec3<T>& a2) {
    if (layout == Rot6dLayout::interleaved) {
        a1 << x[0], x[2], x[4];
        a2 << x[1], x[3], x[5];
    } else {
        a1 << x[0], x[1], x[2];
        a2 << x[3], x[4], x[5];
    }
}
}  // namespace detail

// op: rot6d_to_matrix
// x: [..., 6] 6D rotations in `layout` (default the canonical columns)  ->  R: [..., 3, 3]
// Fused Gram-Schmidt with a hand-written backward (the full derivative, including through b3 = b1 x b2).
template <class T>
Var<T> rot6d_to_matrix(const Var<T>& x, Rot6dLayout layout = Rot6dLayout::columns) {
    const Shape& sx = x.shape();
    if (sx.rank() < 1 || sx[-1] != 6 || sx.rank() >= kMaxDims)
        fail("rot6d_to_matrix: needs x [..., 6] (at most ", kMaxDims - 1, " dims), got ", sx.str());
    const int64_t n = sx.numel() / 6;
    Shape so = sx.without(-1).appended(3).appended(3);
    Tensor<T> out(so);
    const T* px = x.value().data();
    T* po = out.data();
    detail::for_each_frame(n, detail::kRotationMinParallel, [&](int64_t i) {
        try {
            rot6d_to_matrix<T>(px + 6 * i, po + 9 * i, layout);
        } catch (const Error& e) {
            fail(e.what(), " at 6D vector ", i, " of x ", sx.str());
        }
    });
    return make_result("rot6d_to_matrix", std::move(out), needs_grad(x), [x, n, layout](const Tensor<T>& g) {
        const T* px = x.value().data();
        const T* pg = g.data();
        T* gx = x.node()->grad_buffer().data();
        detail::for_each_frame(n, detail::kRotationMinParallel, [&](int64_t i) {
            Vec3<T> a1, a2;
            detail::rot6d_columns_of<T>(px + 6 * i, layout, a1, a2);
            Mat3<T> gM = Eigen::Map<const Mat3<T>>(pg + 9 * i);
            if (layout == Rot6dLayout::rows) gM.transposeInPlace();
            Vec3<T> ga1 = Vec3<T>::Zero(), ga2 = Vec3<T>::Zero();
            detail::gram_schmidt_backward<T>(a1, a2, gM, ga1, ga2);
            T* gi = gx + 6 * i;
            if (layout == Rot6dLayout::interleaved) {
                for (int k = 0; k < 3; ++k) {
                    gi[2 * k] += ga1[k];
                    gi[2 * k + 1] += ga2[k];
                }
            } else {
                for (int k = 0; k < 3; ++k) {
                    gi[k] += ga1[k];
                    gi[3 + k] += ga2[k];
                }
            }
        });
    });
}

// op: matrix_to_rot6d
// R: [..., 3, 3]  ->  x: [..., 6] in `layout` (a selection of six entries; backward scatters them back).
template <class T>
Var<T> matrix_to_rot6d(const Var<T>& R, Rot6dLayout layout = Rot6dLayout::columns) {
    detail::check_rotation_shape("matrix_to_rot6d", R.shape());
    const int64_t n = R.numel() / 9;
    Tensor<T> out(R.shape().without(-1).with(-1, 6));
    const int* idx = detail::rot6d_index(layout);
    const T* pr = R.value().data();
    for (int64_t i = 0; i < n; ++i)
        for (int k = 0; k < 6; ++k) out[6 * i + k] = pr[9 * i + idx[k]];
    return make_result("matrix_to_rot6d", std::move(out), needs_grad(R), [R, n, idx](const Tensor<T>& g) {
        T* gr = R.node()->grad_buffer().data();
        for (int64_t i = 0; i < n; ++i)
            for (int k = 0; k < 6; ++k) gr[9 * i + idx[k]] += g[6 * i + k];
    });
}

namespace detail {
// C = op(A) op(B) for one 3x3 pair (row-major), op = transpose when the flag is set.
template <class T>
Mat3<T> product3(const T* a, const T* b, bool ta, bool tb) {
    Eigen::Map<const Mat3<T>> A(a), B(b);
    if (ta && tb) return A.transpose() * B.transpose();
    if (ta) return A.transpose() * B;
    if (tb) return A * B.transpose();
    return A * B;
}
}  // namespace detail

// op: rotmat_mul
// a: [..., 3, 3]  b: [..., 3, 3] (same leading dims, or either one a single [3, 3])  ->  op(a) op(b)
// with op(m) = m^T when transpose_a / transpose_b is set (R_{t-1}^T R_t without a transpose op).
// Backward (C = A' B', A' = op(A)): gA' = G B'^T, gB' = A'^T G, transposed back when the flag is set;
// a broadcast [3, 3] operand receives the sum over the batch.
template <class T>
Var<T> rotmat_mul(const Var<T>& a, const Var<T>& b, bool transpose_a = false, bool transpose_b = false) {
    detail::check_rotation_shape("rotmat_mul", a.shape());
    detail::check_rotation_shape("rotmat_mul", b.shape());
    const bool broadcast_a = a.rank() == 2 && b.rank() > 2;
    const bool broadcast_b = b.rank() == 2 && a.rank() > 2;
    if (!(a.shape() == b.shape() || broadcast_a || broadcast_b))
        fail("rotmat_mul: a ", a.shape().str(), " and b ", b.shape().str(),
             " need equal shapes, or one of them a single [3, 3]");
    const Shape so = broadcast_a ? b.shape() : a.shape();
    const int64_t n = so.numel() / 9;
    Tensor<T> out(so);
    {
        const T* pa = a.value().data();
        const T* pb = b.value().data();
        T* po = out.data();
        detail::for_each_frame(n, detail::kRotationMinParallel, [&](int64_t i) {
            Eigen::Map<Mat3<T>>(po + 9 * i) =
                detail::product3<T>(pa + (broadcast_a ? 0 : 9 * i), pb + (broadcast_b ? 0 : 9 * i), transpose_a, transpose_b);
        });
    }
    return make_result("rotmat_mul", std::move(out), needs_grad(a, b),
                       [a, b, n, transpose_a, transpose_b, broadcast_a, broadcast_b](const Tensor<T>& g) {
        const T* pa = a.value().data();
        const T* pb = b.value().data();
        const T* pg = g.data();
        if (a.requires_grad()) {
            T* ga = a.node()->grad_buffer().data();
            // gA' = G op(B)^T ; gA = gA' or gA'^T.
            auto one = [&](int64_t i) -> Mat3<T> {
                Eigen::Map<const Mat3<T>> G(pg + 9 * i), B(pb + (broadcast_b ? 0 : 9 * i));
                Mat3<T> gap = transpose_b ? Mat3<T>(G * B) : Mat3<T>(G * B.transpose());
                if (transpose_a) gap.transposeInPlace();
                return gap;
            };
            if (broadcast_a) {
                Mat3<T> acc = Mat3<T>::Zero();
                for (int64_t i = 0; i < n; ++i) acc += one(i);
                Eigen::Map<Mat3<T>>(ga) += acc;
            } else {
                detail::for_each_frame(n, detail::kRotationMinParallel, [&](int64_t i) {
                    Eigen::Map<Mat3<T>>(ga + 9 * i) += one(i);
                });
            }
        }
        if (b.requires_grad()) {
            T* gb = b.node()->grad_buffer().data();
            // gB' = op(A)^T G ; gB = gB' or gB'^T.
            auto one = [&](int64_t i) -> Mat3<T> {
                Eigen::Map<const Mat3<T>> G(pg + 9 * i), A(pa + (broadcast_a ? 0 : 9 * i));
                Mat3<T> gbp = transpose_a ? Mat3<T>(A * G) : Mat3<T>(A.transpose() * G);
                if (transpose_b) gbp.transposeInPlace();
                return gbp;
            };
            if (broadcast_b) {
                Mat3<T> acc = Mat3<T>::Zero();
                for (int64_t i = 0; i < n; ++i) acc += one(i);
                Eigen::Map<Mat3<T>>(gb) += acc;
            } else {
                detail::for_each_frame(n, detail::kRotationMinParallel, [&](int64_t i) {
                    Eigen::Map<Mat3<T>>(gb + 9 * i) += one(i);
                });
            }
        }
    });
}

// op: rotation_transpose
// R: [..., 3, 3]  ->  R^T: [..., 3, 3] (the inverse of a rotation). Backward: gR += G^T.
template <class T>
Var<T> rotation_transpose(const Var<T>& R) {
    detail::check_rotation_shape("rotation_transpose", R.shape());
    const int64_t n = R.numel() / 9;
    Tensor<T> out(R.shape());
    for (int64_t i = 0; i < n; ++i)
        Eigen::Map<Mat3<T>>(out.data() + 9 * i) = Eigen::Map<const Mat3<T>>(R.value().data() + 9 * i).transpose();
    return make_result("rotation_transpose", std::move(out), needs_grad(R), [R, n](const Tensor<T>& g) {
        T* gr = R.node()->grad_buffer().data();
        for (int64_t i = 0; i < n; ++i)
            Eigen::Map<Mat3<T>>(gr + 9 * i) += Eigen::Map<const Mat3<T>>(g.data() + 9 * i).transpose();
    });
}

}  // namespace sparsepose::body
