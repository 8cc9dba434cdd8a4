#pragma once
// Parameter initialisers the nn modules use (uniform, Xavier uniform), drawing from an Rng in row-major order.
#include <cmath>

#include "parameter_store.hpp"

namespace sparsepose::nn {

// t[i] ~ U(lo, hi), row-major order.
template <class T>
void fill_uniform(Tensor<T>& t, Rng& rng, double lo, double hi) {
    for (int64_t i = 0; i < t.numel(); ++i) t[i] = static_cast<T>(rng.uniform(lo, hi));
}

// Xavier / Glorot uniform for a [fan_out, fan_in] matrix: U(-a, a), a = sqrt(6 / (fan_in + fan_out)).
template <class T>
void fill_xavier_uniform(Tensor<T>& t, Rng& rng) {
    if (t.rank() != 2) fail("fill_xavier_uniform: needs a matrix, got ", t.shape().str());
    const double a = std::sqrt(6.0 / static_cast<double>(t.dim(0) + t.dim(1)));
    fill_uniform(t, rng, -a, a);
}

}  // namespace sparsepose::nn
