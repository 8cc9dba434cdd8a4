#pragma once
// The LSTM cell's element-wise step (PyTorch's nn.LSTM gate order i, f, g, o), shared by the training op
// (nn/lstm_op.hpp) and the runtime (runtime/pipeline.hpp).
//
// Shapes, for n units of one batch row (n <= H; the four gate blocks sit at stride H):
//   gates [4H] in: the pre-activations W_ih x (+ the recurrent product when it was already added);
//              out: the activations i, f, g, o (the op saves them for backward)
//   bias [4H] or null (b_ih + b_hh), rec [4 rec_stride] or null (W_hh h_{t-1} computed apart), c_prev [n] or null
//   i = sigmoid(z_i), f = sigmoid(z_f), g = tanh(z_g), o = sigmoid(z_o)      (z = gates + bias + rec)
//   c_out [n] = f * c_prev + i * g,   h_out [n] = o * tanh(c_out)           (c_out may alias c_prev)
// lstm_cell_ref: the same formulas in double precision, one unit at a time (the test oracle).
#include <cmath>
#include <cstdint>

#include <Eigen/Core>

namespace sparsepose::kernels {

template <class T>
void lstm_cell(int64_t n, int64_t H, T* gates, const T* bias, const T* rec, int64_t rec_stride, const T* c_prev,
               T* c_out, T* h_out) {
    using A = Eigen::Array<T, Eigen::Dynamic, 1>;
    using CA = Eigen::Map<const A>;
    for (int k = 0; k < 4; ++k) {
        Eigen::Map<A> z(gates + k * H, n);
        if (bias && rec)
            z += CA(bias + k * H, n) + CA(rec + k * rec_stride, n);
        else if (bias)
            z += CA(bias + k * H, n);
        else if (rec)
            z += CA(rec + k * rec_stride, n);
        if (k == 2)
            z = z.tanh();
        else
            z = z.logistic();
    }
    Eigen::Map<A> i(gates, n), f(gates + H, n), g(gates + 2 * H, n), o(gates + 3 * H, n);
    Eigen::Map<A> c(c_out, n);
    if (c_prev)
        c = f * CA(c_prev, n) + i * g;
    else
        c = i * g;
    Eigen::Map<A>(h_out, n) = o * c.tanh();
}

template <class T>
void lstm_cell_ref(int64_t n, int64_t H, T* gates, const T* bias, const T* rec, int64_t rec_stride, const T* c_prev,
                   T* c_out, T* h_out) {
    auto sig = [](double z) { return 1.0 / (1.0 + std::exp(-z)); };
    for (int64_t u = 0; u < n; ++u) {
        double z[4];
        for (int k = 0; k < 4; ++k)
            z[k] = double(gates[k * H + u]) + (bias ? double(bias[k * H + u]) : 0.0) +
                   (rec ? double(rec[k * rec_stride + u]) : 0.0);
        const double i = sig(z[0]), f = sig(z[1]), g = std::tanh(z[2]), o = sig(z[3]);
        const double c = f * (c_prev ? double(c_prev[u]) : 0.0) + i * g;
        gates[u] = T(i);
        gates[H + u] = T(f);
        gates[2 * H + u] = T(g);
        gates[3 * H + u] = T(o);
        c_out[u] = T(c);
        h_out[u] = T(o * std::tanh(c));
    }
}

}  // namespace sparsepose::kernels
