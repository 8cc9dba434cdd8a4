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
    Tensor<T> mask(x.shape());
    const T keep_scale = p < 1.0 ? static_cast<T>(1.0 / (1.0 - p)) : T(0);
    T* pm = mask.data();
    rng.draw_each(n, [&](int64_t i, Rng& g) { pm[i] = g.uniform() < p ? T(0) : keep_scale; });  // core/rng.hpp
    Tensor<T> out(x.shape());
    const T* px = x.value().data();
    T* po = out.data();
    detail::for_ranges(n, [&](int64_t b, int64_t e) {
        for (int64_t i = b; i < e; ++i) po[i] = px[i] * pm[i];
    });
    return make_result("dropout", std::move(out), needs_grad(x), [x, mask](const Tensor<T>& g) {
        const T* m = mask.data();
        detail::accumulate_scaled(x.node()->grad_buffer().data(), g.data(), g.numel(), [m](int64_t i) { return m[i]; });
    });
}

}  // namespace sparsepose
