#pragma once
// nn::Linear: y = x W^T + b (PyTorch nn.Linear), over the fused core op linear().
//
// Shapes: x: [..., in]  weight: [out, in]  bias: [out]  ->  y: [..., out]
// Parameters (state_dict names): `weight` [out, in], `bias` [out] (unless bias = false).
// Init (PyTorch's reset_parameters): weight ~ kaiming_uniform(a = sqrt 5) = U(-1/sqrt(in), 1/sqrt(in)),
// bias ~ U(-1/sqrt(in), 1/sqrt(in)), drawn from the store's rng (weight first, row-major, then bias).
#include <cmath>
#include <string>

#include "../core/init.hpp"
#include "../core/ops.hpp"
#include "parameter_store.hpp"

namespace sparsepose::nn {

// Typed view of a Linear layer's weights for kernels on plain buffers (the runtime): pointers into the
// parameters (valid while the module lives), the sizes, and the state_dict name for error messages.
template <class T>
struct LinearWeights {
    const T* weight = nullptr;  // [out, in] row-major
    const T* bias = nullptr;    // [out] or null
    int64_t in = 0, out = 0;
    std::string name;           // the weight's state_dict name, e.g. "encoder.layers.0.linear1.weight"
};

template <class T>
class Linear : public Module<T> {
public:
    Linear(ParameterStore<T>& store, const std::string& prefix, int64_t in_features, int64_t out_features,
           bool bias = true)
        : Module<T>(store, prefix), in_(in_features), out_(out_features) {
        if (in_features <= 0 || out_features <= 0)
            fail("Linear '", prefix, "': in_features and out_features must be > 0, got ", in_features, " and ",
                 out_features);
        weight_ = &this->add_parameter("weight", Shape{out_features, in_features});
        if (bias) bias_ = &this->add_parameter("bias", Shape{out_features});
        reset_parameters();
    }

    // PyTorch's default init (see the header comment).
    void reset_parameters() {
        Tensor<T> no_bias;
        init::linear_default(weight_->value, bias_ ? bias_->value : no_bias, this->store().rng());
    }

    // x: [..., in] -> [..., out]
    Var<T> forward(const Var<T>& x) const {
        if (x.rank() < 1 || x.dim(-1) != in_)
            fail("Linear '", this->prefix(), "': input ", x.shape().str(), " does not end in in_features = ", in_);
        return linear(x, weight_->var(), bias_ ? bias_->var() : Var<T>());
    }

    LinearWeights<T> weights() const {
        return LinearWeights<T>{weight_->value.data(), bias_ ? bias_->value.data() : nullptr, in_, out_, weight_->name};
    }

    Parameter<T>& weight() const { return *weight_; }
    bool has_bias() const { return bias_ != nullptr; }
    Parameter<T>& bias() const {
        if (!bias_) fail("Linear '", this->prefix(), "' has no bias");
        return *bias_;
    }
    int64_t in_features() const { return in_; }
    int64_t out_features() const { return out_; }

private:
    int64_t in_, out_;
    Parameter<T>* weight_ = nullptr;
    Parameter<T>* bias_ = nullptr;
};

}  // namespace sparsepose::nn
