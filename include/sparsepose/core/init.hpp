#pragma once
// Parameter initialisers (sparsepose::init), all filling a Tensor<T>& in place from an explicit Rng&.
// Every function draws exactly one value per element (two uniforms per pair of normals, see Rng) in
// row-major order, so a seed reproduces the same tensor on every platform.
//
// Fans follow PyTorch (torch.nn.init._calculate_fan_in_and_fan_out): for a weight [O, I, k...] the
// receptive field is prod(k...), fan_in = I * rf, fan_out = O * rf; fewer than 2 dims throws.
//   uniform(t, rng, lo, hi)                U(lo, hi)
//   normal(t, rng, mean, std)              N(mean, std^2)
//   xavier_uniform(t, rng, gain = 1)       U(-b, b), b = gain sqrt(6 / (fan_in + fan_out))
//   xavier_normal(t, rng, gain = 1)        N(0, s^2), s = gain sqrt(2 / (fan_in + fan_out))
//   kaiming_uniform(t, rng, a = 0, mode)   U(-b, b), b = sqrt(3) gain / sqrt(fan), gain = sqrt(2 / (1 + a^2))
//   kaiming_normal(t, rng, a = 0, mode)    N(0, s^2), s = gain / sqrt(fan)  (leaky-ReLU gain; a = 0 is ReLU)
//   linear_default(weight [O, I], bias [O] or undefined, rng)
//       PyTorch's nn.Linear.reset_parameters: weight kaiming_uniform with a = sqrt(5), which is
//       U(-1/sqrt(I), 1/sqrt(I)); bias U(-1/sqrt(I), 1/sqrt(I)). Weight first, then bias.
#include <cmath>
#include <string>

#include "rng.hpp"
#include "tensor.hpp"

namespace sparsepose::init {

enum class FanMode { fan_in, fan_out };

struct Fans {
    int64_t fan_in = 0;
    int64_t fan_out = 0;
};

inline Fans fans(const Shape& s, const char* who = "init") {
    if (s.rank() < 2)
        fail(who, ": fan in and fan out need a tensor of at least 2 dims, got ", s.str());
    const int64_t rf = s.prod(2, s.rank());
    return Fans{s[1] * rf, s[0] * rf};
}

// torch.nn.init.calculate_gain for "linear", "sigmoid", "tanh", "relu", "leaky_relu" (param = slope).
inline double calculate_gain(const std::string& nonlinearity, double param = 0.01) {
    if (nonlinearity == "linear" || nonlinearity == "sigmoid") return 1.0;
    if (nonlinearity == "tanh") return 5.0 / 3.0;
    if (nonlinearity == "relu") return std::sqrt(2.0);
    if (nonlinearity == "leaky_relu") return std::sqrt(2.0 / (1.0 + param * param));
    fail("init::calculate_gain: unknown nonlinearity '", nonlinearity,
         "' (expected linear, sigmoid, tanh, relu or leaky_relu)");
}

template <class T>
void uniform(Tensor<T>& t, Rng& rng, double lo, double hi) {
    if (!(lo <= hi) || !std::isfinite(lo) || !std::isfinite(hi))
        fail("init::uniform: bounds [", lo, ", ", hi, ") are invalid for tensor ", t.shape().str());
    T* p = t.data();
    for (int64_t i = 0; i < t.numel(); ++i) p[i] = static_cast<T>(rng.uniform(lo, hi));
}

template <class T>
void normal(Tensor<T>& t, Rng& rng, double mean, double std) {
    if (!(std >= 0.0) || !std::isfinite(std) || !std::isfinite(mean))
        fail("init::normal: mean ", mean, " / std ", std, " are invalid for tensor ", t.shape().str());
    T* p = t.data();
    for (int64_t i = 0; i < t.numel(); ++i) p[i] = static_cast<T>(rng.normal(mean, std));
}

namespace detail {
inline int64_t checked_fan(const Shape& s, FanMode mode, const char* who) {
    const Fans f = fans(s, who);
    const int64_t fan = mode == FanMode::fan_in ? f.fan_in : f.fan_out;
    if (fan <= 0) fail(who, ": tensor ", s.str(), " has an empty fan");
    return fan;
}
}  // namespace detail

template <class T>
void xavier_uniform(Tensor<T>& t, Rng& rng, double gain = 1.0) {
    const Fans f = fans(t.shape(), "init::xavier_uniform");
    if (f.fan_in + f.fan_out <= 0) fail("init::xavier_uniform: tensor ", t.shape().str(), " has empty fans");
    const double b = gain * std::sqrt(6.0 / static_cast<double>(f.fan_in + f.fan_out));
    uniform(t, rng, -b, b);
}

template <class T>
void xavier_normal(Tensor<T>& t, Rng& rng, double gain = 1.0) {
    const Fans f = fans(t.shape(), "init::xavier_normal");
    if (f.fan_in + f.fan_out <= 0) fail("init::xavier_normal: tensor ", t.shape().str(), " has empty fans");
    normal(t, rng, 0.0, gain * std::sqrt(2.0 / static_cast<double>(f.fan_in + f.fan_out)));
}

template <class T>
void kaiming_uniform(Tensor<T>& t, Rng& rng, double a = 0.0, FanMode mode = FanMode::fan_in) {
    const int64_t fan = detail::checked_fan(t.shape(), mode, "init::kaiming_uniform");
    const double b = std::sqrt(3.0) * calculate_gain("leaky_relu", a) / std::sqrt(static_cast<double>(fan));
    uniform(t, rng, -b, b);
}

template <class T>
void kaiming_normal(Tensor<T>& t, Rng& rng, double a = 0.0, FanMode mode = FanMode::fan_in) {
    const int64_t fan = detail::checked_fan(t.shape(), mode, "init::kaiming_normal");
    normal(t, rng, 0.0, calculate_gain("leaky_relu", a) / std::sqrt(static_cast<double>(fan)));
}

// PyTorch's default nn.Linear initialisation; pass an undefined Tensor for a Linear without bias.
template <class T>
void linear_default(Tensor<T>& weight, Tensor<T>& bias, Rng& rng) {
    if (weight.rank() != 2) fail("init::linear_default: weight must be [O, I], got ", weight.shape().str());
    kaiming_uniform(weight, rng, std::sqrt(5.0));
    if (bias.defined()) {
        if (bias.rank() != 1 || bias.dim(0) != weight.dim(0))
            fail("init::linear_default: bias must be [", weight.dim(0), "] for weight ", weight.shape().str(), ", got ",
                 bias.shape().str());
        const double b = 1.0 / std::sqrt(static_cast<double>(weight.dim(1)));
        uniform(bias, rng, -b, b);
    }
}

}  // namespace sparsepose::init
