#pragma once
// The VAE-HMD baseline of the paper's Table 1 (Dittadi et al. 2021), as the paper's code builds it
// (VAEBasedNN; docs/vaehmd.md), in two models trained one after the other:
//
//   VaeHmdPose (kind "vaehmd_pose", `train vaehmd-pose`): a VAE of single full poses
//     encoder: pose [B, 132] -> Linear(132 -> H) -> `blocks` LinearResidualBlocks -> Linear(H -> 2L)
//     decoder: z [B, L] -> Linear(L -> H) -> `blocks` LinearResidualBlocks -> Linear(H -> 132)
//   VaeHmd (kind "vaehmd", `train vaehmd --prior RUN`): the pose VAE's decoder, loaded and frozen, under
//     a new encoder of the last W = `window` frames of X (the normalized Eq. 4-7 signals [B, W, 54], the
//     sequence model's input):
//       W > 1: Linear(54 -> C) per frame, C = H / 2     [B, W, C]  (frames are the channels)
//              n ConvResidualBlocks (CoordConv1d, kernel 3, over the feature axis), AvgPool1d(2)
//              n ConvResidualBlocks, AvgPool1d(2)         [B, W, C / 4]
//              flatten, LayerNorm(W C / 4), Linear(W C / 4 -> H), n LinearResidualBlocks, Linear(H -> 2L)
//              with n = max(1, blocks / 3) (the reference's k / 3 with k = 3 blocks elsewhere)
//       W = 1: as the pose encoder, on the 54 signals of the frame
//   The pose is the decoder's output: 22 local joint rotations in 6D (canonical columns; joint 0 the
//   global root orientation), our output format.
//
// forward(input) -> {mu [B, L], logvar [B, L], recon [B, 132]}: the encoder's 2L outputs split into mu and
// logvar; the decoded z is
//   training mode:      mu + exp(logvar / 2) eps, eps ~ N(0, I) from the store's generator
//   eval mode:          mu (the default at test time), or, with `eps` given, mu + exp(logvar / 2) eps
//                       (the paper code's test-time sampling, `eval --sample-z`)
// Decisions where the reference leaves a value open (docs/vaehmd.md):
//   - the pose VAE's encoder reads the 132 6D rotations (the reference's per-joint 3 + 6 layout of
//     positions and rotations is one of its options; only the decoder is kept, so this choice only shapes
//     how the latent space is learned);
//   - the window encoder's features are H / 2 (the reference fixes 128 at H = 256), so H is a multiple of 8;
//   - the frozen decoder keeps its dropout active while the window encoder trains (the reference freezes
//     only requires_grad; its module stays in training mode).
// Parameters: encoder.* and decoder.* (decoder.input, decoder.blocks.<i>.{linear1, linear2, alpha},
// decoder.output: identical names in both models, so phase 2 copies them from the phase-1 file);
// window encoder: encoder.frame, encoder.conv1.<i>, encoder.conv2.<i>, encoder.norm, encoder.hidden,
// encoder.blocks.<i>, encoder.output.
#include <algorithm>
#include <memory>
#include <string>
#include <vector>

#include "../core/ops.hpp"
#include "../nn/layer_norm.hpp"
#include "../nn/linear.hpp"
#include "../nn/residual_blocks.hpp"
#include "config.hpp"
#include "model_base.hpp"
#include "motion_decoder.hpp"  // kPoseDim
#include "sparse_encoder.hpp"  // kSparseDim

namespace sparsepose::model {

template <class T>
struct VaeHmdOutput {
    Var<T> mu;      // [B, L]
    Var<T> logvar;  // [B, L]
    Var<T> recon;   // [B, 132] raw 6D
};

// The config's model.vaehmd, or a clear error naming the file (the block is optional in a config).
inline const VaeHmdConfig& vaehmd_config(const Config& c) {
    if (!c.model.vaehmd)
        fail(c.file.empty() ? std::string("the config") : c.file,
             ": model.vaehmd is missing (the VAE-HMD baseline needs {\"latent\", \"hidden\", \"blocks\", \"window\", "
             "\"dropout\", \"beta\"}; configs/small.json has one)");
    return *c.model.vaehmd;
}

namespace detail {

// A stack of LinearResidualBlocks `prefix<i>.`.
template <class T>
class LinearBlocks {
public:
    LinearBlocks(nn::ParameterStore<T>& store, const std::string& prefix, int64_t n, int64_t width, double dropout) {
        for (int64_t i = 0; i < n; ++i)
            blocks_.push_back(
                std::make_unique<nn::LinearResidualBlock<T>>(store, prefix + std::to_string(i) + ".", width, dropout));
    }
    Var<T> forward(Var<T> x) const {
        for (const auto& b : blocks_) x = b->forward(x);
        return x;
    }

private:
    std::vector<std::unique_ptr<nn::LinearResidualBlock<T>>> blocks_;
};

// x [B, I] -> Linear(I -> H) -> blocks -> Linear(H -> out): the pose encoder, the decoder, the 1-frame encoder.
template <class T>
class LinearStack {
public:
    LinearStack(nn::ParameterStore<T>& store, const std::string& prefix, int64_t in, int64_t out, const VaeHmdConfig& c)
        : input_(store, prefix + "input.", in, c.hidden), blocks_(store, prefix + "blocks.", c.blocks, c.hidden, c.dropout),
          output_(store, prefix + "output.", c.hidden, out) {}
    Var<T> forward(const Var<T>& x) const { return output_.forward(blocks_.forward(input_.forward(x))); }

private:
    nn::Linear<T> input_;
    LinearBlocks<T> blocks_;
    nn::Linear<T> output_;
};

// The window encoder for W > 1 (header comment).
template <class T>
class WindowConvEncoder {
public:
    WindowConvEncoder(nn::ParameterStore<T>& store, const std::string& prefix, const VaeHmdConfig& c)
        : w_(c.window), f_(c.hidden / 2), frame_(store, prefix + "frame.", kSparseDim, c.hidden / 2),
          norm_(store, prefix + "norm.", c.window * (c.hidden / 8)),
          hidden_(store, prefix + "hidden.", c.window * (c.hidden / 8), c.hidden),
          blocks_(store, prefix + "blocks.", n_of(c), c.hidden, c.dropout), output_(store, prefix + "output.", c.hidden, 2 * c.latent) {
        for (int64_t i = 0; i < n_of(c); ++i)
            conv1_.push_back(std::make_unique<nn::ConvResidualBlock<T>>(store, prefix + "conv1." + std::to_string(i) + ".",
                                                                        c.window, c.dropout));
        for (int64_t i = 0; i < n_of(c); ++i)
            conv2_.push_back(std::make_unique<nn::ConvResidualBlock<T>>(store, prefix + "conv2." + std::to_string(i) + ".",
                                                                        c.window, c.dropout));
    }
    static int64_t n_of(const VaeHmdConfig& c) { return std::max<int64_t>(1, c.blocks / 3); }

    // x [B, W, 54] -> [B, 2L]
    Var<T> forward(const Var<T>& x) const {
        Var<T> h = frame_.forward(x);  // [B, W, C]
        for (const auto& b : conv1_) h = b->forward(h);
        h = nn::avg_pool_pairs(h);     // [B, W, C / 2]
        for (const auto& b : conv2_) h = b->forward(h);
        h = nn::avg_pool_pairs(h);     // [B, W, C / 4]
        h = reshape(h, Shape{x.dim(0), w_ * (f_ / 4)});
        return output_.forward(blocks_.forward(hidden_.forward(norm_.forward(h))));
    }

private:
    int64_t w_, f_;
    nn::Linear<T> frame_;
    std::vector<std::unique_ptr<nn::ConvResidualBlock<T>>> conv1_, conv2_;
    nn::LayerNorm<T> norm_;
    nn::Linear<T> hidden_;
    LinearBlocks<T> blocks_;
    nn::Linear<T> output_;
};

// Splits [B, 2L] into mu and logvar and decodes z (header comment: training samples, eval decodes mu
// unless eps [B, L] is given).
template <class T>
VaeHmdOutput<T> split_and_decode(const Var<T>& enc, int64_t L, const LinearStack<T>& decoder, nn::ParameterStore<T>& store,
                                 const Tensor<T>* eps) {
    VaeHmdOutput<T> out;
    out.mu = slice(enc, 1, 0, L);
    out.logvar = slice(enc, 1, L, 2 * L);
    Var<T> z = out.mu;
    Tensor<T> e;
    if (eps) {
        if (eps->shape() != out.mu.shape())
            fail("VAE-HMD: eps must be ", out.mu.shape().str(), " (one row per window), got ", eps->shape().str());
        e = *eps;
    } else if (store.training()) {
        e = Tensor<T>(out.mu.shape());
        // batch-keyed under data-parallel training (core/rng.hpp): row b's eps depends on its window only
        store.rng().draw_each(e.numel(), [&](int64_t i, Rng& g) { e.data()[i] = static_cast<T>(g.normal()); });
    }
    if (e.defined()) z = add(out.mu, mul(exp(scale(out.logvar, T(0.5))), Var<T>::constant(e)));
    out.recon = decoder.forward(z);
    return out;
}

}  // namespace detail

// Phase 1: the pose VAE.
template <class T>
class VaeHmdPose : public ModelBase<T> {
public:
    static constexpr const char* kKind = "vaehmd_pose";

    VaeHmdPose(const VaeHmdConfig& c, uint64_t seed)
        : ModelBase<T>(kKind, seed), cfg_(c), encoder_(this->store(), "encoder.", kPoseDim, 2 * c.latent, c),
          decoder_(this->store(), "decoder.", c.latent, kPoseDim, c) {
        this->finish_construction();
    }

    // pose [B, 132] -> {mu, logvar, recon [B, 132]}
    VaeHmdOutput<T> forward(const Var<T>& pose, const Tensor<T>* eps = nullptr) const {
        if (pose.rank() != 2 || pose.dim(1) != kPoseDim || pose.dim(0) < 1)
            fail("VaeHmdPose: poses must be [B, 132], got ", pose.shape().str());
        return detail::split_and_decode(encoder_.forward(pose), cfg_.latent, decoder_, this->store(), eps);
    }
    const VaeHmdConfig& config() const { return cfg_; }

private:
    VaeHmdConfig cfg_;
    detail::LinearStack<T> encoder_, decoder_;
};

// Phase 2: the window encoder over the pose VAE's decoder (the decoder is loaded and frozen by the stage,
// train/train_vaehmd.hpp; load_decoder_from copies it).
template <class T>
class VaeHmd : public ModelBase<T> {
public:
    static constexpr const char* kKind = "vaehmd";
    static constexpr const char* kDecoderPrefix = "decoder.";

    VaeHmd(const VaeHmdConfig& c, uint64_t seed) : ModelBase<T>(kKind, seed), cfg_(c) {
        if (c.window > 1) conv_ = std::make_unique<detail::WindowConvEncoder<T>>(this->store(), "encoder.", c);
        else linear_ = std::make_unique<detail::LinearStack<T>>(this->store(), "encoder.", kSparseDim, 2 * c.latent, c);
        decoder_ = std::make_unique<detail::LinearStack<T>>(this->store(), kDecoderPrefix, c.latent, kPoseDim, c);
        this->finish_construction();
    }

    // x [B, W, 54] normalized signals (Eq. 4-7), the last frame last -> {mu, logvar, recon [B, 132]}
    VaeHmdOutput<T> forward(const Var<T>& x, const Tensor<T>* eps = nullptr) const {
        if (x.rank() != 3 || x.dim(1) != cfg_.window || x.dim(2) != kSparseDim || x.dim(0) < 1)
            fail("VaeHmd: the input must be [B, ", cfg_.window, ", 54] (window ", cfg_.window, "), got ", x.shape().str());
        const Var<T> enc = conv_ ? conv_->forward(x) : linear_->forward(reshape(x, Shape{x.dim(0), kSparseDim}));
        return detail::split_and_decode(enc, cfg_.latent, *decoder_, this->store(), eps);
    }

    // Copies every decoder.* parameter of a trained pose VAE (same latent, hidden, blocks) into this model.
    void load_decoder_from(const VaeHmdPose<T>& pose) {
        const auto& src = pose.store().entries();
        int64_t copied = 0;
        for (auto& p : this->store().entries()) {
            if (p.name.compare(0, std::string(kDecoderPrefix).size(), kDecoderPrefix) != 0) continue;
            const nn::Parameter<T>* q = nullptr;
            for (const auto& s : src)
                if (s.name == p.name) q = &s;
            if (!q || q->value.shape() != p.value.shape())
                fail("VaeHmd: the pose VAE has no parameter ", p.name, " of shape ", p.value.shape().str(),
                     " (a pose VAE of other sizes?)");
            std::copy(q->value.data(), q->value.data() + p.value.numel(), p.value.data());
            ++copied;
        }
        if (copied == 0) fail("VaeHmd: no decoder parameters to copy");
    }
    void freeze_decoder() { this->store().set_trainable(kDecoderPrefix, false); }

    const VaeHmdConfig& config() const { return cfg_; }
    int64_t window() const { return cfg_.window; }

private:
    VaeHmdConfig cfg_;
    std::unique_ptr<detail::WindowConvEncoder<T>> conv_;
    std::unique_ptr<detail::LinearStack<T>> linear_;
    std::unique_ptr<detail::LinearStack<T>> decoder_;
};

}  // namespace sparsepose::model
