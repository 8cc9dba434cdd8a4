#pragma once
// Element-wise binary ops with the broadcasts the models need.
//
// Shapes: a: [..., C]   b: the same shape, a one-element tensor (scalar), or a row vector [C] / [1, C]
//         (also the mirror case: a broadcast against b). out: the larger shape.
// Backward: the broadcast operand's gradient is reduced (summed) back to its own shape.
#include "../tape.hpp"

namespace sparsepose {

enum class Broadcast { same, scalar, row };

namespace detail {
inline bool is_row_of(const Shape& small, const Shape& big) {
    if (big.rank() == 0 || small.rank() == 0) return false;
    if (small[-1] != big[-1]) return false;
    return small.numel() == small[-1];
}
// Decides how `b` broadcasts against `a`; throws naming the op and both shapes.
inline Broadcast broadcast_kind(const char* op, const Shape& a, const Shape& b) {
    if (a == b) return Broadcast::same;
    if (b.numel() == 1) return Broadcast::scalar;
    if (is_row_of(b, a)) return Broadcast::row;
    fail(op, ": shapes ", a.str(), " and ", b.str(),
         " do not broadcast (need equal shapes, a one-element tensor, or a row vector matching the last dim)");
}

// Reduces g (shape of the big operand) into the small operand's gradient buffer. A fresh buffer is
// written, not zero-filled and added to (Node::grad_buffer_to_write).
template <class T>
void accumulate_reduced(const Var<T>& small, const Tensor<T>& g, Broadcast kind) {
    if (kind == Broadcast::same) {
        small.accumulate_grad(g);
        return;
    }
    bool fresh = false;
    Tensor<T>& buf = small.node()->grad_buffer_to_write(fresh);
    if (kind == Broadcast::scalar) {
        buf[0] = (fresh ? T(0) : buf[0]) + g.array().sum();
        return;
    }
    auto gm = g.matrix();
    Eigen::Map<Eigen::Matrix<T, 1, Eigen::Dynamic>> row(buf.data(), gm.cols());
    if (fresh)
        row = gm.colwise().sum();
    else
        row += gm.colwise().sum();
}

// Applies f(a_i, b_j) with b broadcast to a. Shapes already validated.
template <class T, class F>
Tensor<T> broadcast_apply(const Tensor<T>& a, const Tensor<T>& b, Broadcast kind, F f) {
    Tensor<T> out = Tensor<T>::uninitialized(a.shape());  // every element written below
    const int64_t n = a.numel();
    const T* pa = a.data();
    const T* pb = b.data();
    T* po = out.data();
    if (kind == Broadcast::same) {
        for (int64_t i = 0; i < n; ++i) po[i] = f(pa[i], pb[i]);
    } else if (kind == Broadcast::scalar) {
        const T s = pb[0];
        for (int64_t i = 0; i < n; ++i) po[i] = f(pa[i], s);
    } else {
        const int64_t c = a.cols();
        for (int64_t i = 0; i < n; ++i) po[i] = f(pa[i], pb[i % c]);
    }
    return out;
}

// Orders the operands so that `big` has the output shape; returns false when swapped.
template <class T>
bool big_first(const Var<T>& a, const Var<T>& b) {
    return !(a.numel() < b.numel());
}
}  // namespace detail

// op: add
// out = a + b (broadcast as above).
template <class T>
Var<T> add(const Var<T>& a, const Var<T>& b) {
    if (!detail::big_first(a, b)) return add(b, a);
    Broadcast kind = detail::broadcast_kind("add", a.shape(), b.shape());
    Tensor<T> out = detail::broadcast_apply(a.value(), b.value(), kind, [](T x, T y) { return x + y; });
    return make_result("add", std::move(out), needs_grad(a, b), [a, b, kind](const Tensor<T>& g) {
        if (a.requires_grad()) a.accumulate_grad(g);
        if (b.requires_grad()) detail::accumulate_reduced(b, g, kind);
    });
}

// op: sub
// out = a - b.
template <class T>
Var<T> sub(const Var<T>& a, const Var<T>& b) {
    if (!detail::big_first(a, b)) {
        // a is the broadcast operand: out = -(b - a) keeps one code path.
        Broadcast kind = detail::broadcast_kind("sub", b.shape(), a.shape());
        Tensor<T> out = detail::broadcast_apply(b.value(), a.value(), kind, [](T y, T x) { return x - y; });
        return make_result("sub", std::move(out), needs_grad(a, b), [a, b, kind](const Tensor<T>& g) {
            if (b.requires_grad()) b.node()->grad_buffer().array() -= g.array();
            if (a.requires_grad()) detail::accumulate_reduced(a, g, kind);
        });
    }
    Broadcast kind = detail::broadcast_kind("sub", a.shape(), b.shape());
    Tensor<T> out = detail::broadcast_apply(a.value(), b.value(), kind, [](T x, T y) { return x - y; });
    return make_result("sub", std::move(out), needs_grad(a, b), [a, b, kind](const Tensor<T>& g) {
        if (a.requires_grad()) a.accumulate_grad(g);
        if (b.requires_grad()) {
            Tensor<T> ng = g.clone();
            ng.array() = -ng.array();
            detail::accumulate_reduced(b, ng, kind);
        }
    });
}

// op: mul
// out = a * b (element-wise).
template <class T>
Var<T> mul(const Var<T>& a, const Var<T>& b) {
    if (!detail::big_first(a, b)) return mul(b, a);
    Broadcast kind = detail::broadcast_kind("mul", a.shape(), b.shape());
    Tensor<T> out = detail::broadcast_apply(a.value(), b.value(), kind, [](T x, T y) { return x * y; });
    return make_result("mul", std::move(out), needs_grad(a, b), [a, b, kind](const Tensor<T>& g) {
        if (a.requires_grad()) {
            Tensor<T> ga = detail::broadcast_apply(g, b.value(), kind, [](T gi, T y) { return gi * y; });
            a.accumulate_grad(ga);
        }
        if (b.requires_grad()) {
            Tensor<T> gb(g.shape());
            gb.array() = g.array() * a.value().array();
            detail::accumulate_reduced(b, gb, kind);
        }
    });
}

// op: div
// out = a / b (element-wise).
template <class T>
Var<T> div(const Var<T>& a, const Var<T>& b) {
    if (!detail::big_first(a, b)) {
        // a broadcast against b: out_i = a_j / b_i.
        Broadcast kind = detail::broadcast_kind("div", b.shape(), a.shape());
        Tensor<T> out = detail::broadcast_apply(b.value(), a.value(), kind, [](T y, T x) { return x / y; });
        Tensor<T> saved = out;
        return make_result("div", std::move(out), needs_grad(a, b), [a, b, kind, saved](const Tensor<T>& g) {
            if (a.requires_grad()) {
                Tensor<T> ga(g.shape());
                ga.array() = g.array() / b.value().array();
                detail::accumulate_reduced(a, ga, kind);
            }
            if (b.requires_grad())
                b.node()->grad_buffer().array() -= g.array() * saved.array() / b.value().array();
        });
    }
    Broadcast kind = detail::broadcast_kind("div", a.shape(), b.shape());
    Tensor<T> out = detail::broadcast_apply(a.value(), b.value(), kind, [](T x, T y) { return x / y; });
    Tensor<T> saved = out;
    return make_result("div", std::move(out), needs_grad(a, b), [a, b, kind, saved](const Tensor<T>& g) {
        if (a.requires_grad()) {
            Tensor<T> ga = detail::broadcast_apply(g, b.value(), kind, [](T gi, T y) { return gi / y; });
            a.accumulate_grad(ga);
        }
        if (b.requires_grad()) {
            // d(a/b)/db = -(a/b)/b
            Tensor<T> gb = detail::broadcast_apply(saved, b.value(), kind, [](T q, T y) { return -q / y; });
            gb.array() *= g.array();
            detail::accumulate_reduced(b, gb, kind);
        }
    });
}

template <class T>
Var<T> operator+(const Var<T>& a, const Var<T>& b) { return add(a, b); }
template <class T>
Var<T> operator-(const Var<T>& a, const Var<T>& b) { return sub(a, b); }
template <class T>
Var<T> operator*(const Var<T>& a, const Var<T>& b) { return mul(a, b); }
template <class T>
Var<T> operator/(const Var<T>& a, const Var<T>& b) { return div(a, b); }

}  // namespace sparsepose
