#pragma once
// nn::TransformerDecoderLayer and nn::TransformerDecoder (a stack with an optional final norm), as
// PyTorch's (batch_first = True).
//
// Shapes: tgt [B, Tq, E], memory [B, Tm, E] (any Tm >= 1)  ->  [B, Tq, E]
//   tgt_mask: the self-attention masks (over tgt); memory_mask: the cross-attention masks
//   (key padding [B, Tm], [Tq, Tm]).
// Parameters of a layer (state_dict names): self_attn.*, multihead_attn.* (the cross attention; both
//   with in_proj_weight [3E, E], in_proj_bias [3E], out_proj.weight, out_proj.bias), linear1.*,
//   linear2.*, norm1.*, norm2.*, norm3.*. Stack: layers.<i>.*, and norm.* when final_norm.
// Post-norm: x = norm1(x + drop1(SA(x))); x = norm2(x + drop2(CA(x, mem))); x = norm3(x + drop3(FF(x)))
// Pre-norm:  x = x + drop1(SA(norm1(x))); x = x + drop2(CA(norm2(x), mem)); x = x + drop3(FF(norm3(x)))
#include <memory>
#include <vector>

#include "dropout.hpp"
#include "layer_norm.hpp"
#include "linear.hpp"
#include "multihead_attention.hpp"
#include "transformer_config.hpp"

namespace sparsepose::nn {

template <class T>
class TransformerDecoderLayer : public Module<T> {
public:
    TransformerDecoderLayer(ParameterStore<T>& store, const std::string& prefix, const TransformerLayerConfig& cfg)
        : Module<T>(store, prefix),
          cfg_(validated(cfg, prefix)),
          self_attn_(store, this->child("self_attn"), cfg.d_model, cfg.nhead, cfg.dropout),
          cross_attn_(store, this->child("multihead_attn"), cfg.d_model, cfg.nhead, cfg.dropout),
          linear1_(store, this->child("linear1"), cfg.d_model, cfg.dim_feedforward),
          linear2_(store, this->child("linear2"), cfg.dim_feedforward, cfg.d_model),
          norm1_(store, this->child("norm1"), cfg.d_model, cfg.layer_norm_eps),
          norm2_(store, this->child("norm2"), cfg.d_model, cfg.layer_norm_eps),
          norm3_(store, this->child("norm3"), cfg.d_model, cfg.layer_norm_eps),
          drop_(store, cfg.dropout) {}

    // tgt: [B, Tq, E], memory: [B, Tm, E] -> [B, Tq, E]
    Var<T> forward(const Var<T>& tgt, const Var<T>& memory, const AttentionMask<T>& tgt_mask = AttentionMask<T>(),
                   const AttentionMask<T>& memory_mask = AttentionMask<T>()) const {
        if (tgt.rank() != 3 || tgt.dim(2) != cfg_.d_model || memory.rank() != 3 || memory.dim(2) != cfg_.d_model ||
            memory.dim(0) != tgt.dim(0) || memory.dim(1) == 0)
            fail("TransformerDecoderLayer '", this->prefix(), "': needs tgt [B, Tq, ", cfg_.d_model, "] and memory [B, Tm, ",
                 cfg_.d_model, "] with Tm >= 1, got tgt ", tgt.shape().str(), " and memory ", memory.shape().str());
        if (cfg_.norm_first) {
            Var<T> x = add(tgt, drop_.forward(self_attn_.self_attention(norm1_.forward(tgt), tgt_mask)));
            x = add(x, drop_.forward(cross_attn_.cross_attention(norm2_.forward(x), memory, memory_mask)));
            return add(x, drop_.forward(feed_forward(norm3_.forward(x))));
        }
        Var<T> x = norm1_.forward(add(tgt, drop_.forward(self_attn_.self_attention(tgt, tgt_mask))));
        x = norm2_.forward(add(x, drop_.forward(cross_attn_.cross_attention(x, memory, memory_mask))));
        return norm3_.forward(add(x, drop_.forward(feed_forward(x))));
    }

    const TransformerLayerConfig& config() const { return cfg_; }

private:
    static const TransformerLayerConfig& validated(const TransformerLayerConfig& c, const std::string& prefix) {
        c.validate("TransformerDecoderLayer '" + prefix + "'");
        return c;
    }
    Var<T> feed_forward(const Var<T>& x) const {
        return linear2_.forward(drop_.forward(apply_activation(cfg_.activation, linear1_.forward(x))));
    }

    TransformerLayerConfig cfg_;
    MultiheadAttention<T> self_attn_, cross_attn_;
    Linear<T> linear1_, linear2_;
    LayerNorm<T> norm1_, norm2_, norm3_;
    Dropout<T> drop_;
};

template <class T>
class TransformerDecoder : public Module<T> {
public:
    TransformerDecoder(ParameterStore<T>& store, const std::string& prefix, const TransformerLayerConfig& cfg,
                       int64_t num_layers, bool final_norm = false)
        : Module<T>(store, prefix) {
        if (num_layers <= 0) fail("TransformerDecoder '", prefix, "': num_layers must be > 0, got ", num_layers);
        for (int64_t i = 0; i < num_layers; ++i)
            layers_.push_back(std::make_unique<TransformerDecoderLayer<T>>(
                store, this->child("layers." + std::to_string(i)), cfg));
        if (final_norm) norm_ = std::make_unique<LayerNorm<T>>(store, this->child("norm"), cfg.d_model, cfg.layer_norm_eps);
    }

    // tgt: [B, Tq, E], memory: [B, Tm, E] -> [B, Tq, E]; the same masks for every layer.
    Var<T> forward(const Var<T>& tgt, const Var<T>& memory, const AttentionMask<T>& tgt_mask = AttentionMask<T>(),
                   const AttentionMask<T>& memory_mask = AttentionMask<T>()) const {
        Var<T> h = tgt;
        for (const auto& layer : layers_) h = layer->forward(h, memory, tgt_mask, memory_mask);
        return norm_ ? norm_->forward(h) : h;
    }

    int64_t num_layers() const { return static_cast<int64_t>(layers_.size()); }
    const TransformerDecoderLayer<T>& layer(int64_t i) const { return *layers_.at(static_cast<size_t>(i)); }

private:
    std::vector<std::unique_ptr<TransformerDecoderLayer<T>>> layers_;
    std::unique_ptr<LayerNorm<T>> norm_;
};

}  // namespace sparsepose::nn
