#pragma once
// Shape ops: reshape (a view), transpose and permute (copies), slice, concat, stack.
//
// Shapes:
//   reshape(x [s], shape)             -> [shape], same element count; SHARES x's buffer (a view)
//   permute(x [d0..dr-1], dims)       -> [d_dims[0], ..., d_dims[r-1]]  (dims a permutation; negative ok)
//   transpose(x, a, b)                -> x with dims a and b swapped
//   slice(x, axis, start, end)        -> x with dim `axis` cut to [start, end) (negative = from the end)
//   concat({x_k [..., n_k, ...]}, axis) -> [..., sum n_k, ...] (all other dims equal)
//   stack({x_k [s]}, axis)            -> s with a new dim of size K inserted at `axis` (0..rank)
// Backward: reshape reshapes the gradient (no copy); the others scatter-add g into the matching
// positions of each input's gradient. No op here does arithmetic besides that +=.
#include <vector>

#include "../tape.hpp"

namespace sparsepose {

// op: reshape
// A view: out.value() and x.value() share one buffer. Backward: gx += g viewed as x's shape.
template <class T>
Var<T> reshape(const Var<T>& x, const Shape& shape) {
    if (shape.numel() != x.numel())
        fail("reshape: cannot view ", x.shape().str(), " (", x.numel(), " elements) as ", shape.str(), " (",
             shape.numel(), " elements)");
    Tensor<T> out = x.value().reshape(shape);
    const Shape in_shape = x.shape();
    return make_result("reshape", std::move(out), needs_grad(x),
                       [x, in_shape](const Tensor<T>& g) { x.accumulate_grad(g.reshape(in_shape)); });
}

namespace detail {
// Walks the output of a permutation in row-major order; out dim i is input dim perm[i].
// scatter = false: dst[o] = src[in_offset(o)]   (forward; dst has the output shape)
// scatter = true:  dst[in_offset(o)] += src[o]  (backward; src is the output gradient)
template <class T>
void permute_walk(const Shape& in, const std::vector<int>& perm, const T* src, T* dst, bool scatter) {
    const int r = in.rank();
    const int64_t n = in.numel();
    if (n == 0) return;
    int64_t in_stride[kMaxDims] = {}, out_dim[kMaxDims] = {}, step[kMaxDims] = {};
    int64_t s = 1;
    for (int i = r - 1; i >= 0; --i) {
        in_stride[i] = s;
        s *= in[i];
    }
    for (int i = 0; i < r; ++i) {
        out_dim[i] = in[perm[static_cast<size_t>(i)]];
        step[i] = in_stride[perm[static_cast<size_t>(i)]];
    }
    if (r == 0) {
        if (scatter) dst[0] += src[0];
        else dst[0] = src[0];
        return;
    }
    int64_t idx[kMaxDims] = {};
    int64_t off = 0;
    const int64_t last = out_dim[r - 1], last_step = step[r - 1];
    for (int64_t o = 0; o < n; o += last) {
        if (scatter)
            for (int64_t k = 0; k < last; ++k) dst[off + k * last_step] += src[o + k];
        else
            for (int64_t k = 0; k < last; ++k) dst[o + k] = src[off + k * last_step];
        // Odometer over the outer dims.
        for (int i = r - 2; i >= 0; --i) {
            off += step[i];
            if (++idx[i] < out_dim[i]) break;
            off -= step[i] * out_dim[i];
            idx[i] = 0;
        }
    }
}

template <class T>
Var<T> permute_impl(const char* op, const Var<T>& x, std::vector<int> perm) {
    const Shape& in = x.shape();
    const int r = in.rank();
    std::vector<bool> seen(static_cast<size_t>(r), false);
    bool ok = static_cast<int>(perm.size()) == r;
    for (size_t i = 0; ok && i < perm.size(); ++i) {
        int a = perm[i] < 0 ? perm[i] + r : perm[i];
        ok = a >= 0 && a < r && !seen[static_cast<size_t>(a)];
        if (ok) {
            seen[static_cast<size_t>(a)] = true;
            perm[i] = a;
        }
    }
    if (!ok) {
        std::string d = "(";
        for (size_t i = 0; i < perm.size(); ++i) d += (i ? ", " : "") + std::to_string(perm[i]);
        fail(op, ": dims ", d, ") are not a permutation of the ", r, " dims of x ", in.str());
    }
    std::vector<int64_t> od(static_cast<size_t>(r));
    for (int i = 0; i < r; ++i) od[static_cast<size_t>(i)] = in[perm[static_cast<size_t>(i)]];
    Tensor<T> out{Shape(od)};
    permute_walk(in, perm, x.value().data(), out.data(), false);
    return make_result(op, std::move(out), needs_grad(x), [x, perm](const Tensor<T>& g) {
        permute_walk(x.shape(), perm, g.data(), x.node()->grad_buffer().data(), true);
    });
}
}  // namespace detail

// op: permute
// out dim i = x dim dims[i] (a copy). Backward: gx += g permuted back.
template <class T>
Var<T> permute(const Var<T>& x, const std::vector<int>& dims) {
    return detail::permute_impl("permute", x, dims);
}

// op: transpose
// Swaps dims a and b (a copy).
template <class T>
Var<T> transpose(const Var<T>& x, int a, int b) {
    const int r = x.rank();
    const int na = a < 0 ? a + r : a, nb = b < 0 ? b + r : b;
    if (na < 0 || na >= r || nb < 0 || nb >= r)
        fail("transpose: dims (", a, ", ", b, ") are out of range for x ", x.shape().str());
    std::vector<int> perm(static_cast<size_t>(r));
    for (int i = 0; i < r; ++i) perm[static_cast<size_t>(i)] = i;
    std::swap(perm[static_cast<size_t>(na)], perm[static_cast<size_t>(nb)]);
    return detail::permute_impl("transpose", x, perm);
}

// op: slice
// x: [..., N, ...] -> [..., end - start, ...] along `axis`; start/end may count from the end when
// negative; after that 0 <= start <= end <= N is required.
template <class T>
Var<T> slice(const Var<T>& x, int axis, int64_t start, int64_t end) {
    const Shape& s = x.shape();
    if (s.rank() == 0) fail("slice: cannot slice a scalar ", s.str());
    if (axis < -s.rank() || axis >= s.rank())
        fail("slice: axis ", axis, " is out of range for x ", s.str());
    const int a = s.normalize(axis);
    const int64_t N = s[a];
    const int64_t b = start < 0 ? start + N : start;
    const int64_t e = end < 0 ? end + N : end;
    if (b < 0 || e > N || b > e)
        fail("slice: range [", start, ", ", end, ") is out of range for dim ", axis, " (size ", N, ") of x ",
             s.str());
    const int64_t outer = s.prod(0, a), inner = s.prod(a + 1, s.rank()), len = e - b;
    Tensor<T> out(s.with(a, len));
    const T* px = x.value().data();
    T* po = out.data();
    for (int64_t o = 0; o < outer; ++o)
        std::copy(px + (o * N + b) * inner, px + (o * N + e) * inner, po + o * len * inner);
    return make_result("slice", std::move(out), needs_grad(x), [x, outer, inner, N, b, len](const Tensor<T>& g) {
        T* gx = x.node()->grad_buffer().data();
        const T* pg = g.data();
        for (int64_t o = 0; o < outer; ++o) {
            T* dst = gx + (o * N + b) * inner;
            const T* src = pg + o * len * inner;
            for (int64_t k = 0; k < len * inner; ++k) dst[k] += src[k];
        }
    });
}

// op: concat
// Joins xs along `axis`; every other dim must match.
template <class T>
Var<T> concat(const std::vector<Var<T>>& xs, int axis) {
    if (xs.empty()) fail("concat: needs at least one input");
    const Shape& s0 = xs[0].shape();
    if (s0.rank() == 0) fail("concat: cannot concatenate scalars ", s0.str(), " (use stack)");
    if (axis < -s0.rank() || axis >= s0.rank()) fail("concat: axis ", axis, " is out of range for x[0] ", s0.str());
    const int a = s0.normalize(axis);
    int64_t total = 0;
    for (size_t k = 0; k < xs.size(); ++k) {
        const Shape& sk = xs[k].shape();
        bool ok = sk.rank() == s0.rank();
        for (int i = 0; ok && i < s0.rank(); ++i) ok = i == a || sk[i] == s0[i];
        if (!ok)
            fail("concat: x[", k, "] ", sk.str(), " does not match x[0] ", s0.str(), " outside axis ", axis);
        total += sk[a];
    }
    const int64_t outer = s0.prod(0, a), inner = s0.prod(a + 1, s0.rank());
    Tensor<T> out(s0.with(a, total));
    T* po = out.data();
    std::vector<int64_t> sizes(xs.size());
    int64_t at = 0;
    for (size_t k = 0; k < xs.size(); ++k) {
        const int64_t nk = xs[k].dim(a);
        sizes[k] = nk;
        const T* pk = xs[k].value().data();
        for (int64_t o = 0; o < outer; ++o)
            std::copy(pk + o * nk * inner, pk + (o + 1) * nk * inner, po + (o * total + at) * inner);
        at += nk;
    }
    return make_result("concat", std::move(out), needs_grad_any(xs),
                       [xs, sizes, outer, inner, total](const Tensor<T>& g) {
        int64_t at = 0;
        for (size_t k = 0; k < xs.size(); ++k) {
            const int64_t nk = sizes[k];
            if (xs[k].requires_grad()) {
                T* gk = xs[k].node()->grad_buffer().data();
                for (int64_t o = 0; o < outer; ++o) {
                    const T* src = g.data() + (o * total + at) * inner;
                    T* dst = gk + o * nk * inner;
                    for (int64_t i = 0; i < nk * inner; ++i) dst[i] += src[i];
                }
            }
            at += nk;
        }
    });
}

// op: stack
// K inputs of one shape s -> s with K inserted at `axis` (0..rank(s), negative counts from rank + 1).
template <class T>
Var<T> stack(const std::vector<Var<T>>& xs, int axis) {
    if (xs.empty()) fail("stack: needs at least one input");
    const Shape& s0 = xs[0].shape();
    const int r = s0.rank();
    const int a = axis < 0 ? axis + r + 1 : axis;
    if (a < 0 || a > r) fail("stack: axis ", axis, " is out of range for inputs of shape ", s0.str());
    if (r + 1 > kMaxDims) fail("stack: inputs ", s0.str(), " already have ", kMaxDims, " dims");
    for (size_t k = 1; k < xs.size(); ++k)
        if (xs[k].shape() != s0) fail("stack: x[", k, "] ", xs[k].shape().str(), " does not match x[0] ", s0.str());
    const int64_t K = static_cast<int64_t>(xs.size());
    const int64_t outer = s0.prod(0, a), inner = s0.prod(a, r);
    std::vector<int64_t> od = s0.to_vector();
    od.insert(od.begin() + a, K);
    Tensor<T> out{Shape(od)};
    T* po = out.data();
    for (int64_t k = 0; k < K; ++k) {
        const T* pk = xs[static_cast<size_t>(k)].value().data();
        for (int64_t o = 0; o < outer; ++o) std::copy(pk + o * inner, pk + (o + 1) * inner, po + (o * K + k) * inner);
    }
    return make_result("stack", std::move(out), needs_grad_any(xs), [xs, outer, inner, K](const Tensor<T>& g) {
        for (int64_t k = 0; k < K; ++k) {
            const Var<T>& xk = xs[static_cast<size_t>(k)];
            if (!xk.requires_grad()) continue;
            T* gk = xk.node()->grad_buffer().data();
            for (int64_t o = 0; o < outer; ++o) {
                const T* src = g.data() + (o * K + k) * inner;
                for (int64_t i = 0; i < inner; ++i) gk[o * inner + i] += src[i];
            }
        }
    });
}

}  // namespace sparsepose
