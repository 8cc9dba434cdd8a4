#pragma once
// nn::LayerNorm over the last dim (PyTorch nn.LayerNorm(normalized_shape = C)), over the fused core op.
//
// Shapes: x: [..., C] -> [..., C].  Parameters: `weight` [C] (init 1), `bias` [C] (init 0), unless
// elementwise_affine = false.  eps: added to the biased variance (PyTorch default 1e-5).
#include "../core/ops.hpp"
#include "parameter_store.hpp"

namespace sparsepose::nn {

// Typed view of a LayerNorm's weights for kernels on plain buffers (see LinearWeights).
template <class T>
struct LayerNormWeights {
    const T* weight = nullptr;  // [C] or null (no affine map)
    const T* bias = nullptr;    // [C] or null
    int64_t size = 0;
    T eps = T(1e-5);
};

template <class T>
class LayerNorm : public Module<T> {
public:
    LayerNorm(ParameterStore<T>& store, const std::string& prefix, int64_t normalized_shape, double eps = 1e-5,
              bool elementwise_affine = true)
        : Module<T>(store, prefix), c_(normalized_shape), eps_(eps) {
        if (normalized_shape <= 0) fail("LayerNorm '", prefix, "': normalized_shape must be > 0, got ", normalized_shape);
        if (!(eps > 0.0)) fail("LayerNorm '", prefix, "': eps must be > 0, got ", eps);
        if (elementwise_affine) {
            weight_ = &this->add_parameter("weight", Shape{c_});
            bias_ = &this->add_parameter("bias", Shape{c_});
            weight_->value.fill(T(1));
        }
    }

    // x: [..., C] -> [..., C]
    Var<T> forward(const Var<T>& x) const {
        if (x.rank() < 1 || x.dim(-1) != c_)
            fail("LayerNorm '", this->prefix(), "': input ", x.shape().str(), " does not end in ", c_);
        if (!weight_) return layer_norm(x, Var<T>(), Var<T>(), static_cast<T>(eps_));
        return layer_norm(x, weight_->var(), bias_->var(), static_cast<T>(eps_));
    }

    LayerNormWeights<T> weights() const {
        return LayerNormWeights<T>{weight_ ? weight_->value.data() : nullptr, bias_ ? bias_->value.data() : nullptr, c_,
                                   static_cast<T>(eps_)};
    }

    int64_t normalized_shape() const { return c_; }
    double eps() const { return eps_; }

private:
    int64_t c_;
    double eps_;
    Parameter<T>* weight_ = nullptr;
    Parameter<T>* bias_ = nullptr;
};

}  // namespace sparsepose::nn
