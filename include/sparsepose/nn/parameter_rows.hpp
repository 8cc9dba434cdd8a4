#pragma once
// parameter_rows(p, begin, end): rows [begin, end) of a parameter's first dim as a graph leaf, without a
// copy; its gradient flows into the same rows of p's gradient. Multi-head attention uses it to apply the
// q rows and the k|v rows of the packed in_proj_weight [3E, E] separately (cross attention).
#include "parameter_store.hpp"

namespace sparsepose::nn {

// Rows [begin, end) of p's first dim as a leaf (a view: no copy). Like Parameter::var(), it accumulates
// into the matching rows of p's gradient when p is trainable and grad mode is on.
template <class T>
Var<T> parameter_rows(const Parameter<T>& p, int64_t begin, int64_t end) {
    const Shape& s = p.value.shape();
    if (s.rank() < 1 || begin < 0 || end < begin || end > s[0])
        fail("parameter_rows: rows [", begin, ", ", end, ") of '", p.name, "' ", s.str(), " are out of range");
    const int64_t inner = s[0] == 0 ? 0 : s.numel() / s[0];
    const Shape sub = s.with(0, end - begin);
    Tensor<T> v = Tensor<T>::view(const_cast<T*>(p.value.data()) + begin * inner, sub);
    if (p.trainable && grad_enabled() && p.grad.defined())
        return Var<T>::leaf(v, Tensor<T>::view(const_cast<T*>(p.grad.data()) + begin * inner, sub));
    return Var<T>::constant(v);
}

}  // namespace sparsepose::nn
