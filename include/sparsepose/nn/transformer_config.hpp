#pragma once
// Configuration of a transformer encoder / decoder layer, with PyTorch's defaults
// (nn.TransformerEncoderLayer / nn.TransformerDecoderLayer; batch_first is always true here).
#include <string>

#include "../core/ops.hpp"

namespace sparsepose::nn {

enum class Activation { relu, gelu, gelu_tanh };

// "relu", "gelu" (exact, erf) or "gelu_tanh" (PyTorch's approximate='tanh').
inline Activation parse_activation(const std::string& name) {
    if (name == "relu") return Activation::relu;
    if (name == "gelu") return Activation::gelu;
    if (name == "gelu_tanh") return Activation::gelu_tanh;
    fail("transformer: unknown activation '", name, "' (expected relu, gelu or gelu_tanh)");
}
inline const char* activation_name(Activation a) {
    switch (a) {
        case Activation::relu: return "relu";
        case Activation::gelu: return "gelu";
        case Activation::gelu_tanh: return "gelu_tanh";
    }
    return "?";
}

template <class T>
Var<T> apply_activation(Activation a, const Var<T>& x) {
    switch (a) {
        case Activation::relu: return relu(x);
        case Activation::gelu: return gelu(x);
        case Activation::gelu_tanh: return gelu_tanh(x);
    }
    fail("transformer: bad activation");
}

struct TransformerLayerConfig {
    int64_t d_model = 512;
    int64_t nhead = 8;
    int64_t dim_feedforward = 2048;
    double dropout = 0.1;  // attention weights, after each sub-layer, and inside the feed-forward
    Activation activation = Activation::relu;
    bool norm_first = false;  // false: post-norm (PyTorch's default); true: pre-norm
    double layer_norm_eps = 1e-5;

    void validate(const std::string& where) const {
        if (d_model <= 0 || nhead <= 0 || d_model % nhead != 0)
            fail(where, ": d_model ", d_model, " must be a positive multiple of nhead ", nhead);
        if (dim_feedforward <= 0) fail(where, ": dim_feedforward must be > 0, got ", dim_feedforward);
        if (!(dropout >= 0.0 && dropout < 1.0)) fail(where, ": dropout must be in [0, 1), got ", dropout);
        if (!(layer_norm_eps > 0.0)) fail(where, ": layer_norm_eps must be > 0, got ", layer_norm_eps);
    }
};

}  // namespace sparsepose::nn
