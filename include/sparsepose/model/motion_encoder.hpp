#pragma once
// MotionEncoder: a motion window -> one motion latent M (paper Section 3.2, Fig. 3; MotionCLIP's
// transformer encoder with a single latent token). The full motion encoder reads the 22 local joint
// rotations in 6D (I = 132); the sparse motion encoder (Section 3.3) is the same module with I = 54.
//
// Shapes: x [B, T, I] with 1 <= T <= window  ->  M [B, D]        (D = d_model)
//   h      = x W_in^T + b_in                                   [B, T, D]
//   tokens = [latent_token ; h]                                [B, T + 1, D]  (token 0 is learned)
//   tokens = dropout(tokens + PE[0 .. T])                      sinusoidal, over the T + 1 tokens
//   out    = TransformerEncoder(tokens)                        post-norm layers, no final norm
//   M      = out[:, 0, :]        (the last layer computes token 0 only: forward_first)
// Parameters (names under the module's prefix): input.weight [D, I], input.bias [D], latent_token [D],
//   encoder.layers.<i>.{self_attn.in_proj_weight, self_attn.in_proj_bias, self_attn.out_proj.weight,
//   self_attn.out_proj.bias, linear1.*, linear2.*, norm1.*, norm2.*}.
// Init: input as nn.Linear (PyTorch default); latent_token ~ N(0, 1) (MotionCLIP's torch.randn query);
//   the layers as nn.TransformerEncoderLayer (nn/). Draw order: input, latent_token, layers.
// Differences from MotionCLIP (the authors' released code): one latent token (MotionCLIP also
// prepends a sigma token it never uses for M), a 132-wide input (22 joints; MotionCLIP pads to 25 joints
// in 150), no action-class index.
// Dropout (training mode of the store only): after the positional encoding (as MotionCLIP's
// PositionalEncoding) and inside the layers.
// VAE variant (latent_tokens = 2; the ACTOR-style prior of Table 4, model.prior_type = actor_vae): two
// learned tokens, mu (the parameter latent_token) and sigma (sigma_token), are prepended; the last layer
// computes both: mu = out[:, 0, :], logvar = out[:, 1, :] (forward_stats). forward() returns mu, which is
// the deterministic latent every later stage reads.
//   tokens = [latent_token ; sigma_token ; h]                  [B, T + 2, D], PE over the T + 2 tokens
// Inference: call under NoGradGuard with the store in eval mode (TrainingModeGuard); nothing is recorded.
#include "../core/ops.hpp"
#include "../core/init.hpp"
#include "../nn/dropout.hpp"
#include "../nn/linear.hpp"
#include "../nn/positional_encoding.hpp"
#include "../nn/transformer_encoder.hpp"
#include "config.hpp"

namespace sparsepose::model {

template <class T>
class MotionEncoder : public nn::Module<T> {
public:
    MotionEncoder(nn::ParameterStore<T>& store, const std::string& prefix, int64_t input_dim,
                  const TransformerConfig& cfg, int64_t window, int64_t latent_tokens = 1)
        : nn::Module<T>(store, prefix),
          cfg_(cfg),
          in_(input_dim),
          window_(checked_window(window, prefix)),
          tokens_(checked_tokens(latent_tokens, prefix)),
          input_(store, this->child("input"), input_dim, cfg.d_model),
          token_(&this->add_parameter("latent_token", Shape{cfg.d_model})),
          pe_(window + latent_tokens, cfg.d_model),
          drop_(store, cfg.dropout),
          encoder_(store, this->child("encoder"), cfg.layer(), cfg.layers) {
        init::normal(token_->value, store.rng(), 0.0, 1.0);
        if (tokens_ == 2) {
            sigma_ = &this->add_parameter("sigma_token", Shape{cfg.d_model});
            init::normal(sigma_->value, store.rng(), 0.0, 1.0);
        }
    }

    // x: [B, T, I] with 1 <= T <= window  ->  [B, D]  (mu for the VAE variant)
    Var<T> forward(const Var<T>& x) const {
        const int64_t B = x.rank() == 3 ? x.dim(0) : 0, D = cfg_.d_model;
        const Var<T> out = forward_tokens(x);
        return reshape(tokens_ == 1 ? out : slice(out, 1, 0, 1), Shape{B, D});
    }

    // The layers, for kernels on plain buffers (runtime/pipeline.hpp reads their typed weights views).
    const nn::Linear<T>& input() const { return input_; }
    const nn::Parameter<T>& latent_token() const { return *token_; }
    const nn::TransformerEncoder<T>& transformer() const { return encoder_; }

    // VAE variant only: x [B, T, I] -> {mu [B, D], logvar [B, D]}.
    std::pair<Var<T>, Var<T>> forward_stats(const Var<T>& x) const {
        if (tokens_ != 2) fail("MotionEncoder '", this->prefix(), "': forward_stats needs the VAE variant (two latent tokens)");
        const Var<T> out = forward_tokens(x);
        const int64_t B = x.dim(0), D = cfg_.d_model;
        return {reshape(slice(out, 1, 0, 1), Shape{B, D}), reshape(slice(out, 1, 1, 2), Shape{B, D})};
    }

    bool is_vae() const { return tokens_ == 2; }

    int64_t input_dim() const { return in_; }
    int64_t d_model() const { return cfg_.d_model; }
    int64_t window() const { return window_; }
    const TransformerConfig& config() const { return cfg_; }

private:
    static int64_t checked_window(int64_t window, const std::string& prefix) {
        if (window < 1) fail("MotionEncoder '", prefix, "': window must be >= 1, got ", window);
        return window;
    }
    static int64_t checked_tokens(int64_t n, const std::string& prefix) {
        if (n != 1 && n != 2) fail("MotionEncoder '", prefix, "': latent_tokens must be 1 or 2 (VAE), got ", n);
        return n;
    }

    // x: [B, T, I] -> the latent tokens of the last layer [B, tokens, D]
    Var<T> forward_tokens(const Var<T>& x) const {
        if (x.rank() != 3 || x.dim(2) != in_ || x.dim(1) < 1 || x.dim(1) > window_ || x.dim(0) < 1)
            fail("MotionEncoder '", this->prefix(), "': input must be [B, T, ", in_, "] with 1 <= T <= window ", window_,
                 ", got ", x.shape().str());
        const int64_t B = x.dim(0), D = cfg_.d_model;
        Var<T> h = input_.forward(x);                                                 // [B, T, D]
        std::vector<Var<T>> parts;
        parts.push_back(add(Var<T>::constant(Tensor<T>(Shape{B, 1, D})), token_->var()));  // [B, 1, D]
        if (tokens_ == 2) parts.push_back(add(Var<T>::constant(Tensor<T>(Shape{B, 1, D})), sigma_->var()));
        parts.push_back(h);
        Var<T> tokens = drop_.forward(pe_.forward(concat(parts, 1)));
        // Only the latent tokens of the last layer are read, so that layer computes them alone (exact; about
        // 1/L of the encoder's multiply-adds saved: 9 % of the paper-size 8-layer encoder, 40 % of the 2-layer small one).
        return encoder_.forward_first(tokens, tokens_);                               // [B, tokens, D]
    }

    TransformerConfig cfg_;
    int64_t in_, window_, tokens_;
    nn::Linear<T> input_;
    nn::Parameter<T>* token_;
    nn::Parameter<T>* sigma_ = nullptr;
    nn::SinusoidalPositionalEncoding<T> pe_;
    nn::Dropout<T> drop_;
    nn::TransformerEncoder<T> encoder_;
};

}  // namespace sparsepose::model
