#pragma once
// Sinusoidal positional encoding (Vaswani et al. 2017; the form MotionCLIP / ACTOR use).
//
// Shapes: table: [max_len, D];  x: [B, T, D] or [T, D] with T <= max_len  ->  out: x's shape
//   pe[p, 2i]   = sin(p * exp(-2i ln(10000) / D))
//   pe[p, 2i+1] = cos(p * exp(-2i ln(10000) / D))
//   out = x + pe[:T]  (the same rows for every batch element).
// An odd D is allowed: the last column is a sine (PyTorch's slicing formula would fail there).
// The table is computed in double and rounded once to T; SinusoidalPositionalEncoding keeps it, so the
// per-call cost is one add.
#include <cmath>

#include "../core/tape.hpp"

namespace sparsepose::nn {

// The table pe [length, d_model].
template <class T>
Tensor<T> sinusoidal_table(int64_t length, int64_t d_model) {
    if (length < 0 || d_model <= 0)
        fail("sinusoidal_table: needs length >= 0 and d_model > 0, got ", length, " and ", d_model);
    Tensor<T> pe(Shape{length, d_model});
    const double k = -std::log(10000.0) / static_cast<double>(d_model);
    for (int64_t j = 0; j < d_model; ++j) {
        const double freq = std::exp(static_cast<double>(j - j % 2) * k);
        for (int64_t p = 0; p < length; ++p) {
            const double a = static_cast<double>(p) * freq;
            pe[p * d_model + j] = static_cast<T>(j % 2 == 0 ? std::sin(a) : std::cos(a));
        }
    }
    return pe;
}

// op: add_positional_encoding
// x: [B, T, D] or [T, D], table: [max_len, D] (a constant)  ->  x + table[:T]; backward: dx += g
template <class T>
Var<T> add_positional_encoding(const Var<T>& x, const Tensor<T>& table) {
    if (x.rank() < 2 || x.rank() > 3 || table.rank() != 2 || x.dim(-1) != table.dim(1) || x.dim(-2) > table.dim(0))
        fail("add_positional_encoding: needs x [B, T, D] or [T, D] with T <= max_len and D matching the table ",
             table.shape().str(), ", got x ", x.shape().str());
    const int64_t Tn = x.dim(-2), D = x.dim(-1), outer = x.rank() == 3 ? x.dim(0) : 1;
    Tensor<T> out(x.shape());
    const T* px = x.value().data();
    const T* pe = table.data();
    T* po = out.data();
    for (int64_t b = 0; b < outer; ++b)
        for (int64_t k = 0; k < Tn * D; ++k) po[b * Tn * D + k] = px[b * Tn * D + k] + pe[k];
    return make_result("add_positional_encoding", std::move(out), needs_grad(x),
                       [x](const Tensor<T>& g) { x.accumulate_grad(g); });
}

// Holds the table for max_len positions (no parameters).
template <class T>
class SinusoidalPositionalEncoding {
public:
    SinusoidalPositionalEncoding(int64_t max_len, int64_t d_model) : table_(sinusoidal_table<T>(max_len, d_model)) {}

    // x: [B, T, D] or [T, D] -> x + pe[:T]
    Var<T> forward(const Var<T>& x) const { return add_positional_encoding(x, table_); }
    // The first `length` rows [length, D] (e.g. the decoder's time queries).
    Tensor<T> rows(int64_t length) const {
        if (length < 0 || length > table_.dim(0))
            fail("SinusoidalPositionalEncoding: ", length, " positions requested, max_len is ", table_.dim(0));
        Tensor<T> t(Shape{length, table_.dim(1)});
        std::copy(table_.data(), table_.data() + length * table_.dim(1), t.data());
        return t;
    }
    const Tensor<T>& table() const { return table_; }
    int64_t max_len() const { return table_.dim(0); }
    int64_t d_model() const { return table_.dim(1); }

private:
    Tensor<T> table_;
};

}  // namespace sparsepose::nn
