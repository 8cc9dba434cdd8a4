#pragma once
// Gradient clipping by global L2 norm, as PyTorch 1.13's torch.nn.utils.clip_grad_norm_(params, max_norm):
//
//   norm_k     = ||g_k||_2 for each gradient tensor k
//   total_norm = ||(norm_1, ..., norm_K)||_2                       (returned: the norm BEFORE clipping)
//   coef       = max_norm / (total_norm + 1e-6)
//   if coef < 1: g_k *= coef for every k                           (PyTorch multiplies by min(coef, 1))
//
//   grads: any number of tensors of any shape. Sums of squares accumulate in double (as ATen's CPU norm
//   does for float) over 8 fixed interleaved lanes, so the result does not depend on the thread count.
// A non-finite total norm is an error naming the first parameter with a non-finite gradient (PyTorch's
// error_if_nonfinite=True), so clipping never silently turns every gradient into NaN.
#include <cmath>
#include <string>
#include <vector>

#include "../core/tensor.hpp"
#include "../nn/parameter_store.hpp"

namespace sparsepose::optim {

namespace detail {
template <class T>
double sum_of_squares(const T* x, int64_t n) {
    double lane[8] = {0, 0, 0, 0, 0, 0, 0, 0};
    int64_t i = 0;
    for (; i + 8 <= n; i += 8)
        for (int l = 0; l < 8; ++l) lane[l] += static_cast<double>(x[i + l]) * static_cast<double>(x[i + l]);
    for (int l = 0; i < n; ++i, ++l) lane[l] += static_cast<double>(x[i]) * static_cast<double>(x[i]);
    return ((lane[0] + lane[1]) + (lane[2] + lane[3])) + ((lane[4] + lane[5]) + (lane[6] + lane[7]));
}
}  // namespace detail

// Clips `grads` in place; `names` (optional, same length) name them in the non-finite error.
template <class T>
double clip_grad_norm(const std::vector<Tensor<T>>& grads, double max_norm, const std::vector<std::string>& names = {}) {
    if (!std::isfinite(max_norm) || max_norm <= 0) fail("clip_grad_norm: max_norm must be a positive number, got ", max_norm);
    if (!names.empty() && names.size() != grads.size())
        fail("clip_grad_norm: ", names.size(), " names for ", grads.size(), " gradients");
    double total_sq = 0;
    for (const auto& g : grads) {
        const T norm_k = static_cast<T>(std::sqrt(detail::sum_of_squares(g.data(), g.numel())));
        total_sq += static_cast<double>(norm_k) * static_cast<double>(norm_k);
    }
    const T total = static_cast<T>(std::sqrt(total_sq));
    if (!std::isfinite(total)) {
        for (size_t k = 0; k < grads.size(); ++k)
            for (int64_t i = 0; i < grads[k].numel(); ++i)
                if (!std::isfinite(grads[k][i]))
                    fail("clip_grad_norm: the gradient of ", names.empty() ? "tensor " + std::to_string(k) : "'" + names[k] + "'",
                         " has a non-finite value (", grads[k][i], " at element ", i, ")");
        fail("clip_grad_norm: the total gradient norm overflows (", total, ")");
    }
    const T coef = static_cast<T>(max_norm) / (total + static_cast<T>(1e-6));
    if (coef < T(1)) {
        for (const auto& g : grads) {
            Tensor<T> view = g;  // shallow: scales the caller's buffer
            view.array() *= coef;
        }
    }
    return static_cast<double>(total);
}

// Clips the gradients of the store's trainable parameters (the ones the optimizer updates).
template <class T>
double clip_grad_norm(nn::ParameterStore<T>& store, double max_norm) {
    if (!store.finalized()) fail("clip_grad_norm: the parameter store is not finalized (call finalize() first)");
    std::vector<Tensor<T>> grads;
    std::vector<std::string> names;
    for (auto& p : store.entries()) {
        if (!p.trainable) continue;
        grads.push_back(p.grad);
        names.push_back(p.name);
    }
    return clip_grad_norm(grads, max_norm, names);
}

}  // namespace sparsepose::optim
