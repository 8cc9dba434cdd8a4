#pragma once
// MotionDecoder: a motion latent M -> a motion window (paper Section 3.2, Fig. 3; MotionCLIP's
// transformer decoder): T time queries attend to the latent as a one-token memory.
//
// Shapes: M [B, D], frames T with 1 <= T <= window  ->  [B, T, O]      (O = 132: 22 joints x 6D)
//   queries = dropout(PE[0 .. T-1])         [B, T, D]   MotionCLIP: the positional encoding of zeros
//   memory  = M as one token                [B, 1, D]
//   h       = TransformerDecoder(queries, memory)       post-norm layers, no final norm
//   out     = h W_out^T + b_out             [B, T, O]   raw 6D (not Gram-Schmidt normalised)
// Parameters (names under the module's prefix): decoder.layers.<i>.{self_attn.*, multihead_attn.*,
//   linear1.*, linear2.*, norm1.*, norm2.*, norm3.*}, output.weight [O, D], output.bias [O].
// Init: the layers as nn.TransformerDecoderLayer, output as nn.Linear. Draw order: layers, output.
// Dropout (training mode only): on the time queries (MotionCLIP's PositionalEncoding) and inside the layers.
#include "../core/ops.hpp"
#include "../nn/dropout.hpp"
#include "../nn/linear.hpp"
#include "../nn/positional_encoding.hpp"
#include "../nn/transformer_decoder.hpp"
#include "config.hpp"

namespace sparsepose::model {

inline constexpr int64_t kPoseDim = 132;  // 22 joints x 6D (canonical columns layout)

template <class T>
class MotionDecoder : public nn::Module<T> {
public:
    MotionDecoder(nn::ParameterStore<T>& store, const std::string& prefix, const TransformerConfig& cfg, int64_t window,
                  int64_t output_dim = kPoseDim)
        : nn::Module<T>(store, prefix),
          cfg_(cfg),
          window_(checked_window(window, prefix)),
          out_dim_(output_dim),
          pe_(window, cfg.d_model),
          drop_(store, cfg.dropout),
          decoder_(store, this->child("decoder"), cfg.layer(), cfg.layers),
          output_(store, this->child("output"), cfg.d_model, output_dim) {}

    // latent: [B, D], 1 <= frames <= window  ->  [B, frames, O]
    Var<T> forward(const Var<T>& latent, int64_t frames) const {
        if (latent.rank() != 2 || latent.dim(1) != cfg_.d_model || latent.dim(0) < 1)
            fail("MotionDecoder '", this->prefix(), "': latent must be [B, ", cfg_.d_model, "], got ",
                 latent.shape().str());
        if (frames < 1 || frames > window_)
            fail("MotionDecoder '", this->prefix(), "': frames must be in [1, window ", window_, "], got ", frames);
        const int64_t B = latent.dim(0), D = cfg_.d_model;
        Tensor<T> q(Shape{B, frames, D});
        const T* pe = pe_.table().data();
        for (int64_t b = 0; b < B; ++b) std::copy(pe, pe + frames * D, q.data() + b * frames * D);
        Var<T> queries = drop_.forward(Var<T>::constant(q));
        Var<T> memory = reshape(latent, Shape{B, 1, D});
        return output_.forward(decoder_.forward(queries, memory));
    }
    // frames = window
    Var<T> forward(const Var<T>& latent) const { return forward(latent, window_); }

    int64_t d_model() const { return cfg_.d_model; }
    int64_t window() const { return window_; }
    int64_t output_dim() const { return out_dim_; }
    const TransformerConfig& config() const { return cfg_; }

private:
    static int64_t checked_window(int64_t window, const std::string& prefix) {
        if (window < 1) fail("MotionDecoder '", prefix, "': window must be >= 1, got ", window);
        return window;
    }

    TransformerConfig cfg_;
    int64_t window_, out_dim_;
    nn::SinusoidalPositionalEncoding<T> pe_;
    nn::Dropout<T> drop_;
    nn::TransformerDecoder<T> decoder_;
    nn::Linear<T> output_;
};

}  // namespace sparsepose::model
