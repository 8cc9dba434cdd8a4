#pragma once
// Inverted dropout with an explicit, seeded generator.
//
// Shapes: x: any shape  ->  out: the same shape.
// training and 0 < p < 1: each element is kept with probability 1 - p and scaled by 1 / (1 - p), so the
//   expectation is unchanged; p = 1 zeroes everything. The mask takes one rng.uniform() per element in
//   row-major order; element i is dropped when that draw is < p. The same mask at any thread count: an
//   unkeyed generator draws serially, a batch-keyed one (training) draws each window's chunk from the
//   window's own generator, the chunks spread over the threads (Rng::draw_ranges_parallel).
// eval (training = false) or p = 0: the identity; returns x itself and does not touch rng.
// Backward: gx += g * mask (mask holds 0 or 1 / (1 - p)).
#include <algorithm>
#include <cmath>
#include <cstdint>

#include "../rng.hpp"
#include "../tape.hpp"
#include "elementwise.hpp"

namespace sparsepose {

namespace detail {

// The dropout rule, once: for i in [0, n), mask[i] = 0 when element i's uniform() draw (in row-major order,
// Rng::draw_ranges_parallel) is < p, else 1 / (1 - p); with x, also out[i] = x[i] * mask[i] in the same pass.
// The dropout op, the attention weights' dropout and the LSTM's dropout between layers all draw through
// this, so a seed drops the same elements in each, at any thread count.
template <class T>
void draw_dropout_mask(Rng& rng, int64_t n, double p, T* mask, const T* x = nullptr, T* out = nullptr) {
    const T keep_scale = p < 1.0 ? static_cast<T>(1.0 / (1.0 - p)) : T(0);
    // uniform() < p compared without the conversion: uniform() = (u >> 11) 2^-53 exactly, so it is < p
    // exactly when the integer u >> 11 is below p 2^53, i.e. below ceil(p 2^53) (core/rng.hpp). Blocks of
    // kBlock draws are made first (the generator's serial loop, a compare and a set per draw: no branch,
    // the drops are random), then turned into the mask and the output in a loop that vectorizes.
    const uint64_t drop_below = static_cast<uint64_t>(std::ceil(p * 9007199254740992.0));  // p 2^53 <= 2^53
    rng.draw_ranges_parallel(n, [&](int64_t begin, int64_t end, Rng& shared) {
        constexpr int64_t kBlock = 256;
        int32_t kept[kBlock];  // 1 = kept, 0 = dropped
        // Local copies, so the generator's state and the threshold stay in registers (through the
        // references the compiler reloaded and stored them on every draw).
        Rng g = shared;
        const uint64_t below = drop_below;
        for (int64_t b = begin; b < end; b += kBlock) {
            const int64_t m = std::min(kBlock, end - b);
            for (int64_t j = 0; j < m; ++j) kept[j] = int32_t((g.next_u64() >> 11) >= below);
            T* __restrict mb = mask + b;
            for (int64_t j = 0; j < m; ++j) mb[j] = keep_scale * static_cast<T>(kept[j]);  // 0 or 1 / (1 - p)
            if (x != nullptr) {
                const T* __restrict xb = x + b;
                T* __restrict ob = out + b;
                for (int64_t j = 0; j < m; ++j) ob[j] = xb[j] * mb[j];
            }
        }
        shared = g;
    });
}

}  // namespace detail

// op: dropout
template <class T>
Var<T> dropout(const Var<T>& x, double p, bool training, Rng& rng) {
    if (!(p >= 0.0 && p <= 1.0)) fail("dropout: p must be in [0, 1], got ", p, " (input ", x.shape().str(), ")");
    if (!training || p == 0.0) return x;
    Tensor<T> mask = Tensor<T>::uninitialized(x.shape());  // mask and out: every element written below
    Tensor<T> out = Tensor<T>::uninitialized(x.shape());
    detail::draw_dropout_mask(rng, x.numel(), p, mask.data(), x.value().data(), out.data());
    return make_result("dropout", std::move(out), needs_grad(x), [x, mask](const Tensor<T>& g) {
        const T* m = mask.data();
        detail::write_or_accumulate_scaled(*x.node(), g, [m](int64_t i) { return m[i]; });
    });
}

}  // namespace sparsepose
