#pragma once
// MotionPrior: the full motion prior (paper Section 3.2): the full motion encoder and decoder in one
// store, trained together (Eq. 8); later stages load it and freeze it (the motion loss Eq. 14 uses its
// encoder, the sparse stage its encoder's latents and, optionally, its decoder).
//
// Shapes: motion [B, T, 132] (22 local joint rotations, 6D canonical columns; T <= window)
//   encode(motion)          -> M [B, D]
//   decode(M, T)            -> [B, T, 132]  (raw 6D)
//   forward(motion)         -> {latent M [B, D], recon [B, T, 132]}
// Parameters: encoder.<MotionEncoder names> (I = 132), decoder.<MotionDecoder names>, e.g.
//   encoder.input.weight, encoder.latent_token, encoder.encoder.layers.0.self_attn.in_proj_weight,
//   decoder.decoder.layers.0.multihead_attn.in_proj_weight, decoder.output.weight.
// Construction: MotionPrior(cfg) seeds the init with cfg.seed; (model, window, seed) for other seeds.
//
// prior_type actor_vae (Table 4 "With a Different Motion Prior", ACTOR's VAE): the encoder has mu and
// sigma tokens (MotionEncoder with 2 latent tokens, parameter encoder.sigma_token added); forward() in
// training mode decodes the reparameterized z = mu + exp(logvar / 2) * eps, eps ~ N(0, I) drawn from the
// store's generator, and returns mu and logvar for the KL term (model::kl_loss); in eval mode it decodes
// mu. encode() is mu in both modes: the sparse encoder, the motion loss and Motion Distance read mu.
#include <memory>
#include <tuple>

#include "config.hpp"
#include "model_base.hpp"
#include "motion_decoder.hpp"
#include "motion_encoder.hpp"

namespace sparsepose::model {

template <class T>
struct PriorOutput {
    Var<T> latent;  // [B, D]
    Var<T> recon;   // [B, T, 132]
    Var<T> logvar;  // [B, D], the VAE prior only (undefined otherwise)
};

template <class T>
class MotionPrior : public ModelBase<T> {
public:
    static constexpr const char* kKind = "motion_prior";

    MotionPrior(const ModelConfig& m, int64_t window, uint64_t seed) : ModelBase<T>(kKind, seed), cfg_(m.prior) {
        vae_ = m.prior_type == PriorType::actor_vae;
        encoder_ = std::make_unique<MotionEncoder<T>>(this->store(), "encoder.", kPoseDim, m.prior, window, vae_ ? 2 : 1);
        decoder_ = std::make_unique<MotionDecoder<T>>(this->store(), "decoder.", m.prior, window, kPoseDim);
        this->finish_construction();
    }
    explicit MotionPrior(const Config& c) : MotionPrior(c.model, c.window, c.seed) {}

    Var<T> encode(const Var<T>& motion) const { return encoder_->forward(motion); }
    Var<T> decode(const Var<T>& latent, int64_t frames) const { return decoder_->forward(latent, frames); }
    PriorOutput<T> forward(const Var<T>& motion) const {
        PriorOutput<T> out;
        if (!vae_) {
            out.latent = encode(motion);
            out.recon = decode(out.latent, motion.dim(1));
            return out;
        }
        std::tie(out.latent, out.logvar) = encoder_->forward_stats(motion);
        Var<T> z = out.latent;
        if (this->training()) {  // reparameterization: z = mu + sigma * eps
            Tensor<T> eps(out.latent.shape());
            this->store().rng().draw_each(eps.numel(), [&](int64_t i, Rng& g) { eps.data()[i] = static_cast<T>(g.normal()); });
            z = add(out.latent, mul(exp(scale(out.logvar, T(0.5))), Var<T>::constant(eps)));
        }
        out.recon = decode(z, motion.dim(1));
        return out;
    }
    bool is_vae() const { return vae_; }

    // Inference (no recording, eval mode for the call): motion [B, T, 132] -> M [B, D].
    Tensor<T> encode_inference(const Tensor<T>& motion) const {
        NoGradGuard no_grad;
        TrainingModeGuard<T> eval(this->store(), false);
        return encode(Var<T>::constant(motion)).value();
    }

    const MotionEncoder<T>& encoder() const { return *encoder_; }
    const MotionDecoder<T>& decoder() const { return *decoder_; }
    int64_t window() const { return encoder_->window(); }
    int64_t d_model() const { return cfg_.d_model; }
    const TransformerConfig& config() const { return cfg_; }

private:
    TransformerConfig cfg_;
    bool vae_ = false;
    std::unique_ptr<MotionEncoder<T>> encoder_;
    std::unique_ptr<MotionDecoder<T>> decoder_;
};

}  // namespace sparsepose::model
