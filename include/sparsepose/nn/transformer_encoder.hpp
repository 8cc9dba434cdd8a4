#pragma once
// nn::TransformerEncoderLayer and nn::TransformerEncoder (a stack with an optional final norm), as
// PyTorch's (batch_first = True).
//
// Shapes: x [B, T, E] -> [B, T, E]; mask: the self-attention masks (key padding [B, T], [T, T], causal).
// Parameters of a layer (state_dict names): self_attn.{in_proj_weight [3E, E], in_proj_bias [3E],
//   out_proj.weight [E, E], out_proj.bias [E]}, linear1.{weight [F, E], bias [F]},
//   linear2.{weight [E, F], bias [E]}, norm1.{weight, bias} [E], norm2.{weight, bias} [E].
// Stack: layers.<i>.<layer names>, and norm.{weight, bias} when final_norm.
// Post-norm (norm_first = false):  x = norm1(x + drop1(SA(x)));  x = norm2(x + drop2(FF(x)))
// Pre-norm  (norm_first = true):   x = x + drop1(SA(norm1(x)));  x = x + drop2(FF(norm2(x)))
// FF(x) = linear2(drop(act(linear1(x)))). Dropout is active in training mode only.
#include <memory>
#include <vector>

#include "../core/ops/shape_ops.hpp"
#include "dropout.hpp"
#include "layer_norm.hpp"
#include "linear.hpp"
#include "multihead_attention.hpp"
#include "transformer_config.hpp"

namespace sparsepose::nn {

// Typed view of a TransformerEncoderLayer's weights for kernels on plain buffers (the runtime).
template <class T>
struct TransformerEncoderLayerWeights {
    MultiheadAttentionWeights<T> self_attn;
    LinearWeights<T> linear1, linear2;
    LayerNormWeights<T> norm1, norm2;
    Activation activation = Activation::gelu;
    bool norm_first = false;
};

template <class T>
class TransformerEncoderLayer : public Module<T> {
public:
    TransformerEncoderLayer(ParameterStore<T>& store, const std::string& prefix, const TransformerLayerConfig& cfg)
        : Module<T>(store, prefix),
          cfg_(validated(cfg, prefix)),
          self_attn_(store, this->child("self_attn"), cfg.d_model, cfg.nhead, cfg.dropout),
          linear1_(store, this->child("linear1"), cfg.d_model, cfg.dim_feedforward),
          linear2_(store, this->child("linear2"), cfg.dim_feedforward, cfg.d_model),
          norm1_(store, this->child("norm1"), cfg.d_model, cfg.layer_norm_eps),
          norm2_(store, this->child("norm2"), cfg.d_model, cfg.layer_norm_eps),
          drop_(store, cfg.dropout) {}

    // x: [B, T, E] -> [B, T, E]
    Var<T> forward(const Var<T>& x, const AttentionMask<T>& mask = AttentionMask<T>()) const {
        if (x.rank() != 3 || x.dim(2) != cfg_.d_model)
            fail("TransformerEncoderLayer '", this->prefix(), "': input must be [B, T, ", cfg_.d_model, "], got ",
                 x.shape().str());
        if (cfg_.norm_first) {
            Var<T> h = norm1_.forward(x);
            Var<T> y = add(x, drop_.forward(self_attn_.self_attention(h, mask)));
            return add(y, drop_.forward(feed_forward(norm2_.forward(y))));
        }
        Var<T> y = norm1_.forward(add(x, drop_.forward(self_attn_.self_attention(x, mask))));
        return norm2_.forward(add(y, drop_.forward(feed_forward(y))));
    }

    // The first `rows` positions of forward(x) only: x [B, T, E] -> [B, rows, E], 1 <= rows <= T.
    // Exact: a position's output depends on every key and value but only on its own query, so the queries,
    // the residuals, the norms and the feed-forward are computed for the first rows alone (the keys and
    // values for all T). A caller that reads only the first positions of a stack's last layer (MotionEncoder:
    // the latent token) saves that layer's feed-forward and most of its projections. Masks: key padding
    // only (a [Tq, Tk] or causal mask is per query row; not needed here, so refused).
    Var<T> forward_first(const Var<T>& x, int64_t rows, const AttentionMask<T>& mask = AttentionMask<T>()) const {
        if (x.rank() != 3 || x.dim(2) != cfg_.d_model)
            fail("TransformerEncoderLayer '", this->prefix(), "': input must be [B, T, ", cfg_.d_model, "], got ",
                 x.shape().str());
        if (rows < 1 || rows > x.dim(1))
            fail("TransformerEncoderLayer '", this->prefix(), "': forward_first needs 1 <= rows <= T = ", x.dim(1),
                 ", got ", rows);
        if (mask.attn.defined() || mask.causal)
            fail("TransformerEncoderLayer '", this->prefix(), "': forward_first takes a key padding mask only");
        if (rows == x.dim(1)) return forward(x, mask);
        if (cfg_.norm_first) {
            Var<T> h = norm1_.forward(x);
            Var<T> y = add(slice(x, 1, 0, rows), drop_.forward(self_attn_.forward(slice(h, 1, 0, rows), h, h, mask)));
            return add(y, drop_.forward(feed_forward(norm2_.forward(y))));
        }
        Var<T> q = slice(x, 1, 0, rows);
        Var<T> y = norm1_.forward(add(q, drop_.forward(self_attn_.forward(q, x, x, mask))));
        return norm2_.forward(add(y, drop_.forward(feed_forward(y))));
    }

    // The last `rows` positions of forward(x) only: x [B, T, E] -> [B, rows, E], 1 <= rows <= T. Exact, as
    // forward_first (a caller that reads only the last position: AvatarPoser's last token). Key padding
    // masks only.
    Var<T> forward_last(const Var<T>& x, int64_t rows, const AttentionMask<T>& mask = AttentionMask<T>()) const {
        if (x.rank() != 3 || x.dim(2) != cfg_.d_model)
            fail("TransformerEncoderLayer '", this->prefix(), "': input must be [B, T, ", cfg_.d_model, "], got ",
                 x.shape().str());
        if (rows < 1 || rows > x.dim(1))
            fail("TransformerEncoderLayer '", this->prefix(), "': forward_last needs 1 <= rows <= T = ", x.dim(1),
                 ", got ", rows);
        if (mask.attn.defined() || mask.causal)
            fail("TransformerEncoderLayer '", this->prefix(), "': forward_last takes a key padding mask only");
        if (rows == x.dim(1)) return forward(x, mask);
        const int64_t n = x.dim(1);
        if (cfg_.norm_first) {
            Var<T> h = norm1_.forward(x);
            Var<T> y = add(slice(x, 1, n - rows, n), drop_.forward(self_attn_.forward(slice(h, 1, n - rows, n), h, h, mask)));
            return add(y, drop_.forward(feed_forward(norm2_.forward(y))));
        }
        Var<T> q = slice(x, 1, n - rows, n);
        Var<T> y = norm1_.forward(add(q, drop_.forward(self_attn_.forward(q, x, x, mask))));
        return norm2_.forward(add(y, drop_.forward(feed_forward(y))));
    }

    const TransformerLayerConfig& config() const { return cfg_; }

    TransformerEncoderLayerWeights<T> weights() const {
        return TransformerEncoderLayerWeights<T>{self_attn_.weights(), linear1_.weights(), linear2_.weights(),
                                                 norm1_.weights(),    norm2_.weights(),   cfg_.activation,
                                                 cfg_.norm_first};
    }

private:
    static const TransformerLayerConfig& validated(const TransformerLayerConfig& c, const std::string& prefix) {
        c.validate("TransformerEncoderLayer '" + prefix + "'");
        return c;
    }
    Var<T> feed_forward(const Var<T>& x) const {
        return linear2_.forward(drop_.forward(apply_activation(cfg_.activation, linear1_.forward(x))));
    }

    TransformerLayerConfig cfg_;
    MultiheadAttention<T> self_attn_;
    Linear<T> linear1_, linear2_;
    LayerNorm<T> norm1_, norm2_;
    Dropout<T> drop_;
};

template <class T>
class TransformerEncoder : public Module<T> {
public:
    TransformerEncoder(ParameterStore<T>& store, const std::string& prefix, const TransformerLayerConfig& cfg,
                       int64_t num_layers, bool final_norm = false)
        : Module<T>(store, prefix) {
        if (num_layers <= 0) fail("TransformerEncoder '", prefix, "': num_layers must be > 0, got ", num_layers);
        for (int64_t i = 0; i < num_layers; ++i)
            layers_.push_back(std::make_unique<TransformerEncoderLayer<T>>(
                store, this->child("layers." + std::to_string(i)), cfg));
        if (final_norm) norm_ = std::make_unique<LayerNorm<T>>(store, this->child("norm"), cfg.d_model, cfg.layer_norm_eps);
    }

    // x: [B, T, E] -> [B, T, E]; the same mask for every layer.
    Var<T> forward(const Var<T>& x, const AttentionMask<T>& mask = AttentionMask<T>()) const {
        Var<T> h = x;
        for (const auto& layer : layers_) h = layer->forward(h, mask);
        return norm_ ? norm_->forward(h) : h;
    }

    // The first `rows` positions of forward(x): x [B, T, E] -> [B, rows, E]. Every layer but the last runs
    // in full; the last computes only those positions (TransformerEncoderLayer::forward_first; exact).
    Var<T> forward_first(const Var<T>& x, int64_t rows, const AttentionMask<T>& mask = AttentionMask<T>()) const {
        Var<T> h = x;
        for (size_t i = 0; i + 1 < layers_.size(); ++i) h = layers_[i]->forward(h, mask);
        h = layers_.back()->forward_first(h, rows, mask);
        return norm_ ? norm_->forward(h) : h;
    }

    // The last `rows` positions of forward(x): x [B, T, E] -> [B, rows, E] (the last layer computes only
    // those; exact).
    Var<T> forward_last(const Var<T>& x, int64_t rows, const AttentionMask<T>& mask = AttentionMask<T>()) const {
        Var<T> h = x;
        for (size_t i = 0; i + 1 < layers_.size(); ++i) h = layers_[i]->forward(h, mask);
        h = layers_.back()->forward_last(h, rows, mask);
        return norm_ ? norm_->forward(h) : h;
    }

    int64_t num_layers() const { return static_cast<int64_t>(layers_.size()); }
    const TransformerEncoderLayer<T>& layer(int64_t i) const { return *layers_.at(static_cast<size_t>(i)); }

private:
    std::vector<std::unique_ptr<TransformerEncoderLayer<T>>> layers_;
    std::unique_ptr<LayerNorm<T>> norm_;
};

}  // namespace sparsepose::nn
