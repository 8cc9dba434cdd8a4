#pragma once
// Inverted dropout with an explicit, seeded generator.
//
// Shapes: x: any shape  ->  out: the same shape.
// training and 0 < p < 1: each element is kept with probability 1 - p and scaled by 1 / (1 - p), so the
//   expectation is unchanged; p = 1 zeroes everything. The mask takes one rng.uniform() per element in
//   row-major order (serially, so a seed gives the same mask at any thread count); element i is dropped
//   when that draw is < p.
// eval (training = false) or p = 0: the identity; returns x itself and does not touch rng.
// Backward: gx += g * mask (mask holds 0 or 1 / (1 - p)).
#include "../rng.hpp"
#include "../tape.hpp"
#include "elementwise.hpp"

namespace sparsepose {

// op: dropout
template <class T>
Var<T> dropout(const Var<T>& x, double p, bool training, Rng& rng) {
    if (!(p >= 0.0 && p <= 1.0)) fail("dropout: p must be in [0, 1], got ", p, " (input ", x.shape().str(), ")");
    if (!training || p == 0.0) return x;
    const int64_t n = x.numel();
    Tensor<T> mask = Tensor<T>::uninitialized(x.shape());  // mask and out: every element written below
    Tensor<T> out = Tensor<T>::uninitialized(x.shape());
    const T keep_scale = p < 1.0 ? static_cast<T>(1.0 / (1.0 - p)) : T(0);
    const T* px = x.value().data();
    T* pm = mask.data();
    T* po = out.data();
    // The draw is serial (the mask must not depend on the thread count), so the output is computed in the
    // same pass. uniform() < p compared without the conversion: uniform() = (u >> 11) 2^-53 exactly, so it
    // is < p exactly when the integer u >> 11 is below p 2^53 (core/rng.hpp).
    const double drop_below = p * 9007199254740992.0;  // p 2^53, exact
    rng.draw_each(n, [&](int64_t i, Rng& g) {
        const T m = double(g.next_u64() >> 11) < drop_below ? T(0) : keep_scale;
        pm[i] = m;
        po[i] = px[i] * m;
    });
    return make_result("dropout", std::move(out), needs_grad(x), [x, mask](const Tensor<T>& g) {
        const T* m = mask.data();
        detail::write_or_accumulate_scaled(*x.node(), g, [m](int64_t i) { return m[i]; });
    });
}

}  // namespace sparsepose
