#pragma once
// Indexing: index_select (a list of positions along one dim) and gather (torch.gather).
//
// Shapes:
//   index_select(x [..., N, ...], axis, idx: K values in [0, N))  -> [..., K, ...]
//     out[o, k, i] = x[o, idx[k], i]; repeated indices are allowed.
//   gather(x, dim, index: IndexTensor of x's rank)                -> index.shape
//     out[i0, .., id, .., ir] = x[i0, .., index[i0, .., id, .., ir], .., ir]  (torch.gather); every dim
//     other than `dim` must satisfy index.shape[d] <= x.shape[d], and values lie in [0, x.shape[dim]).
// Backward: both scatter-add g into x's gradient (+=), so repeated positions sum.
// Out-of-range or negative indices and bad shapes throw, naming the op, the position and the shapes.
#include <vector>

#include "../tape.hpp"

namespace sparsepose {

// A dense row-major tensor of int64 indices (Tensor<T> holds floating point only).
struct IndexTensor {
    Shape shape;
    std::vector<int64_t> values;

    IndexTensor() = default;
    IndexTensor(const Shape& s, std::vector<int64_t> v) : shape(s), values(std::move(v)) {
        if (static_cast<int64_t>(values.size()) != shape.numel())
            fail("IndexTensor: shape ", shape.str(), " needs ", shape.numel(), " values, got ", values.size());
    }
};

// op: index_select
template <class T>
Var<T> index_select(const Var<T>& x, int axis, const std::vector<int64_t>& idx) {
    const Shape& s = x.shape();
    if (s.rank() == 0) fail("index_select: cannot index a scalar ", s.str());
    if (axis < -s.rank() || axis >= s.rank()) fail("index_select: axis ", axis, " is out of range for x ", s.str());
    const int a = s.normalize(axis);
    const int64_t N = s[a], K = static_cast<int64_t>(idx.size());
    for (int64_t k = 0; k < K; ++k)
        if (idx[static_cast<size_t>(k)] < 0 || idx[static_cast<size_t>(k)] >= N)
            fail("index_select: index ", idx[static_cast<size_t>(k)], " at position ", k, " is out of range for dim ",
                 axis, " (size ", N, ") of x ", s.str());
    const int64_t outer = s.prod(0, a), inner = s.prod(a + 1, s.rank());
    Tensor<T> out(s.with(a, K));
    const T* px = x.value().data();
    T* po = out.data();
    for (int64_t o = 0; o < outer; ++o)
        for (int64_t k = 0; k < K; ++k) {
            const T* src = px + (o * N + idx[static_cast<size_t>(k)]) * inner;
            std::copy(src, src + inner, po + (o * K + k) * inner);
        }
    return make_result("index_select", std::move(out), needs_grad(x), [x, idx, outer, inner, N, K](const Tensor<T>& g) {
        T* gx = x.node()->grad_buffer().data();
        const T* pg = g.data();
        for (int64_t o = 0; o < outer; ++o)
            for (int64_t k = 0; k < K; ++k) {
                T* dst = gx + (o * N + idx[static_cast<size_t>(k)]) * inner;
                const T* src = pg + (o * K + k) * inner;
                for (int64_t i = 0; i < inner; ++i) dst[i] += src[i];
            }
    });
}

namespace detail {
// Offsets into x for every element of a gather's output (validated), in output row-major order.
inline std::vector<int64_t> gather_offsets(const Shape& xs, int dim, const IndexTensor& index) {
    const int r = xs.rank();
    const Shape& is = index.shape;
    int64_t xstride[kMaxDims] = {};
    int64_t st = 1;
    for (int i = r - 1; i >= 0; --i) {
        xstride[i] = st;
        st *= xs[i];
    }
    const int64_t n = is.numel();
    std::vector<int64_t> off(static_cast<size_t>(n));
    int64_t idx[kMaxDims] = {};
    for (int64_t e = 0; e < n; ++e) {
        const int64_t v = index.values[static_cast<size_t>(e)];
        if (v < 0 || v >= xs[dim]) {
            std::string pos = "[";
            for (int i = 0; i < r; ++i) pos += (i ? ", " : "") + std::to_string(idx[i]);
            fail("gather: index ", v, " at ", pos, "] is out of range for dim ", dim, " (size ", xs[dim], ") of x ",
                 xs.str(), " (index ", is.str(), ")");
        }
        int64_t o = 0;
        for (int i = 0; i < r; ++i) o += (i == dim ? v : idx[i]) * xstride[i];
        off[static_cast<size_t>(e)] = o;
        for (int i = r - 1; i >= 0; --i) {
            if (++idx[i] < is[i]) break;
            idx[i] = 0;
        }
    }
    return off;
}
}  // namespace detail

// op: gather
template <class T>
Var<T> gather(const Var<T>& x, int dim, const IndexTensor& index) {
    const Shape& xs = x.shape();
    const Shape& is = index.shape;
    if (xs.rank() == 0) fail("gather: cannot gather from a scalar ", xs.str());
    if (dim < -xs.rank() || dim >= xs.rank()) fail("gather: dim ", dim, " is out of range for x ", xs.str());
    const int d = xs.normalize(dim);
    bool ok = is.rank() == xs.rank();
    for (int i = 0; ok && i < xs.rank(); ++i) ok = i == d || is[i] <= xs[i];
    if (!ok)
        fail("gather: index ", is.str(), " must have the rank of x ", xs.str(),
             " and no larger size in any dim other than ", dim);
    std::vector<int64_t> off = detail::gather_offsets(xs, d, index);
    Tensor<T> out(is);
    const T* px = x.value().data();
    T* po = out.data();
    for (size_t e = 0; e < off.size(); ++e) po[e] = px[off[e]];
    return make_result("gather", std::move(out), needs_grad(x), [x, off](const Tensor<T>& g) {
        T* gx = x.node()->grad_buffer().data();
        const T* pg = g.data();
        for (size_t e = 0; e < off.size(); ++e) gx[off[e]] += pg[e];
    });
}

}  // namespace sparsepose
