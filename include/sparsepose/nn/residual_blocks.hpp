#pragma once
// The residual blocks of the VAE-HMD baseline (model/vae_hmd.hpp), as the paper's code builds them
// (its LinearResidualBlock, CoordConv1d and ConvolutionalResidualBlock; docs/vaehmd.md):
//
//   LinearResidualBlock(width, p):   x [..., W] -> x + alpha * Linear2(LeakyReLU(Dropout_p(Linear1(LeakyReLU(x)))))
//   CoordConv1d(C, L):               x [B, C, L] -> Conv1d(C + 1 -> C, kernel 3, padding 1)([x; coords]) [B, C, L]
//                                    coords [B, 1, L] = -1 + 2 l / (L - 1) (CoordConv's added channel)
//   ConvResidualBlock(C, p):         x [B, C, L] -> x + alpha * conv2(LeakyReLU(Dropout_p(conv1(LeakyReLU(x)))))
//   avg_pool_pairs(x):               x [B, C, L] -> [B, C, L / 2], the mean of each pair (AvgPool1d(2))
// LeakyReLU slope 0.01; alpha a learned scalar initialised to 0, so every block starts as the identity.
//
// The convolution is an im2col over existing differentiable ops (pad, 3 shifted slices stacked, one
// linear): no op of its own, so its gradient is the composition's (checked as a layer in the gradient-check
// table, model/vae_hmd_gradcheck_cases.hpp). It is small (16-60 channels, 128 wide):
// im2col costs 3x the input in memory, nothing at these sizes.
// Parameters (state_dict names, PyTorch shapes):
//   LinearResidualBlock: linear1.weight [W, W], linear1.bias, linear2.weight, linear2.bias, alpha [1]
//   CoordConv1d:         weight [C, C + 1, 3], bias [C]
//   ConvResidualBlock:   conv1.{weight, bias}, conv2.{weight, bias}, alpha [1]
// Init: PyTorch's defaults (Linear and Conv1d: U(-1/sqrt(fan_in), 1/sqrt(fan_in)), fan_in = (C + 1) 3 for
// the convolution), in construction order; alpha 0.
#include <cmath>
#include <memory>
#include <string>

#include "../core/init.hpp"
#include "../core/ops.hpp"
#include "dropout.hpp"
#include "linear.hpp"
#include "parameter_store.hpp"

namespace sparsepose::nn {

inline constexpr double kLeakySlope = 0.01;  // nn.LeakyReLU's default, the reference's choice

template <class T>
class LinearResidualBlock : public Module<T> {
public:
    LinearResidualBlock(ParameterStore<T>& store, const std::string& prefix, int64_t width, double dropout)
        : Module<T>(store, prefix), linear1_(store, prefix + "linear1.", width, width),
          linear2_(store, prefix + "linear2.", width, width), dropout_(store, dropout) {
        alpha_ = &this->add_parameter("alpha", Shape{1});
        alpha_->value.fill(T(0));
    }

    // x: [..., W] -> [..., W]
    Var<T> forward(const Var<T>& x) const {
        Var<T> h = linear1_.forward(leaky_relu(x, T(kLeakySlope)));
        h = linear2_.forward(leaky_relu(dropout_.forward(h), T(kLeakySlope)));
        return add(x, mul(h, alpha_->var()));
    }

private:
    Linear<T> linear1_, linear2_;
    Dropout<T> dropout_;
    Parameter<T>* alpha_ = nullptr;
};

// Conv1d over the last axis of [B, C, L] with the CoordConv coordinate channel, kernel 3, zero padding 1.
template <class T>
class CoordConv1d : public Module<T> {
public:
    static constexpr int64_t kKernel = 3;

    CoordConv1d(ParameterStore<T>& store, const std::string& prefix, int64_t channels)
        : Module<T>(store, prefix), c_(channels) {
        if (channels <= 0) fail("CoordConv1d '", prefix, "': channels must be > 0, got ", channels);
        weight_ = &this->add_parameter("weight", Shape{c_, c_ + 1, kKernel});
        bias_ = &this->add_parameter("bias", Shape{c_});
        init::kaiming_uniform(weight_->value, store.rng(), std::sqrt(5.0));  // = U(-1/sqrt(fan_in), ..)
        const double b = 1.0 / std::sqrt(static_cast<double>((c_ + 1) * kKernel));
        init::uniform(bias_->value, store.rng(), -b, b);
    }

    // x: [B, C, L] with L >= 2 -> [B, C, L]
    Var<T> forward(const Var<T>& x) const {
        if (x.rank() != 3 || x.dim(1) != c_ || x.dim(2) < 2)
            fail("CoordConv1d '", this->prefix(), "': input must be [B, ", c_, ", L >= 2], got ", x.shape().str());
        const int64_t B = x.dim(0), L = x.dim(2), Ci = c_ + 1;
        Tensor<T> coords(Shape{B, 1, L});
        for (int64_t b = 0; b < B; ++b)
            for (int64_t l = 0; l < L; ++l) coords[b * L + l] = T(-1) + T(2) * static_cast<T>(l) / static_cast<T>(L - 1);
        const Var<T> zero = Var<T>::constant(Tensor<T>::full(Shape{B, Ci, 1}, T(0)));
        const Var<T> padded = concat(std::vector<Var<T>>{zero, concat(std::vector<Var<T>>{x, Var<T>::constant(coords)}, 1), zero}, 2);
        std::vector<Var<T>> taps;  // tap k of output l reads input l + k - 1
        for (int64_t k = 0; k < kKernel; ++k) taps.push_back(slice(padded, 2, k, k + L));
        // [B, Ci, L, K] -> [B, L, Ci, K] -> [B, L, Ci K]: the order of weight [C, Ci, K] flattened row-major
        const Var<T> cols = reshape(permute(stack(taps, 3), {0, 2, 1, 3}), Shape{B, L, Ci * kKernel});
        const Var<T> y = linear(cols, reshape(weight_->var(), Shape{c_, Ci * kKernel}), bias_->var());  // [B, L, C]
        return permute(y, {0, 2, 1});
    }

    int64_t channels() const { return c_; }

private:
    int64_t c_;
    Parameter<T>* weight_ = nullptr;
    Parameter<T>* bias_ = nullptr;
};

template <class T>
class ConvResidualBlock : public Module<T> {
public:
    ConvResidualBlock(ParameterStore<T>& store, const std::string& prefix, int64_t channels, double dropout)
        : Module<T>(store, prefix), conv1_(store, prefix + "conv1.", channels), conv2_(store, prefix + "conv2.", channels),
          dropout_(store, dropout) {
        alpha_ = &this->add_parameter("alpha", Shape{1});
        alpha_->value.fill(T(0));
    }

    // x: [B, C, L] -> [B, C, L]
    Var<T> forward(const Var<T>& x) const {
        Var<T> h = conv1_.forward(leaky_relu(x, T(kLeakySlope)));
        h = conv2_.forward(leaky_relu(dropout_.forward(h), T(kLeakySlope)));
        return add(x, mul(h, alpha_->var()));
    }

private:
    CoordConv1d<T> conv1_, conv2_;
    Dropout<T> dropout_;
    Parameter<T>* alpha_ = nullptr;
};

// AvgPool1d(kernel 2, stride 2) over the last axis: [B, C, L] (L even) -> [B, C, L / 2].
template <class T>
Var<T> avg_pool_pairs(const Var<T>& x) {
    if (x.rank() != 3 || x.dim(2) % 2 != 0)
        fail("avg_pool_pairs: input must be [B, C, L] with L even, got ", x.shape().str());
    return mean(reshape(x, Shape{x.dim(0), x.dim(1), x.dim(2) / 2, 2}), 3);
}

}  // namespace sparsepose::nn
