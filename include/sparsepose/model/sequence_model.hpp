#pragma once
// SequenceModel: the LSTM sequence model (paper Section 3.4, Fig. 2): per frame the normalized sparse
// motion signals X_t (Eq. 4-7) and the motion embedding E_t = Linear(D -> 64)(M*_t) are concatenated
// (along the feature axis: 54 + 64 = 118), run through a multi-layer LSTM from a zero state, and a
// linear head gives the 22 local joint rotations in 6D at every step.
//
// Shapes: x [B, S, 54] normalized;  latents [B, S, D] (the frozen sparse encoder's M*_t of the window
//   ending at each frame), or an undefined Var for the "No Motion Prior" ablation
//   (motion_embedding = false: the LSTM input is X_t alone, 54 wide)
//   E      = latents W_e^T + b_e                    [B, S, E]      (E = embedding_dim)
//   input  = [x | E]                                [B, S, 54 + E]
//   h      = LSTM(input), zero initial state        [B, S, H]      (every step of the last layer)
//   out    = h W_head^T + b_head                    [B, S, 132]    raw 6D
// Causal use (evaluation): the prediction for frame t is out[:, S - 1] of the window ending at t.
// Parameters: embedding.weight [E, D], embedding.bias [E] (only with motion_embedding),
//   lstm.weight_ih_l<k>, lstm.weight_hh_l<k>, lstm.bias_ih_l<k>, lstm.bias_hh_l<k>,
//   head.weight [132, H], head.bias [132].
// Init: PyTorch defaults (nn.Linear, nn.LSTM); draw order embedding, lstm, head.
// Dropout (training mode only): between LSTM layers (nn.LSTM's dropout).
#include <memory>

#include "../core/ops.hpp"
#include "../nn/linear.hpp"
#include "../nn/lstm.hpp"
#include "config.hpp"
#include "model_base.hpp"
#include "motion_decoder.hpp"
#include "sparse_encoder.hpp"

namespace sparsepose::model {

// The sequence model's layers on any store under a prefix: SequenceModel (prefix "") and the finetuning
// run of Table 4 (train/train_finetune.hpp, prefix "sequence.", beside the sparse encoder it trains).
template <class T>
class SequenceLayers {
public:
    SequenceLayers(nn::ParameterStore<T>& store, const std::string& prefix, const ModelConfig& m)
        : cfg_(m.sequence), latent_dim_(m.sparse.d_model), emb_dim_(m.embedding_dim) {
        if (cfg_.motion_embedding)
            embedding_ = std::make_unique<nn::Linear<T>>(store, prefix + "embedding.", latent_dim_, emb_dim_);
        nn::LstmConfig lc;
        lc.input_size = kSparseDim + (cfg_.motion_embedding ? emb_dim_ : 0);
        lc.hidden_size = cfg_.hidden;
        lc.num_layers = cfg_.layers;
        lc.dropout = cfg_.dropout;
        lstm_ = std::make_unique<nn::LSTM<T>>(store, prefix + "lstm.", lc);
        head_ = std::make_unique<nn::Linear<T>>(store, prefix + "head.", cfg_.hidden, kPoseDim);
    }

    // x: [B, S, 54]; latents: [B, S, D] (undefined for the ablation) -> [B, S, 132]
    Var<T> forward(const Var<T>& x, const Var<T>& latents = Var<T>()) const {
        if (x.rank() != 3 || x.dim(2) != kSparseDim || x.dim(0) < 1 || x.dim(1) < 1)
            fail("SequenceModel: x must be [B, S, 54], got ", x.shape().str());
        Var<T> input = x;
        if (cfg_.motion_embedding) {
            if (!latents.defined())
                fail("SequenceModel: this model uses motion embeddings (motion_embedding = true) but no latents were given");
            if (latents.rank() != 3 || latents.dim(0) != x.dim(0) || latents.dim(1) != x.dim(1) ||
                latents.dim(2) != latent_dim_)
                fail("SequenceModel: latents must be [B, S, ", latent_dim_, "] matching x ", x.shape().str(), ", got ",
                     latents.shape().str());
            input = concat(std::vector<Var<T>>{x, embedding_->forward(latents)}, 2);
        } else if (latents.defined()) {
            fail("SequenceModel: the No Motion Prior model (motion_embedding = false) takes no latents, got ",
                 latents.shape().str());
        }
        return head_->forward(lstm_->forward(input).y);
    }

    // The layers, for kernels on plain buffers (runtime/pipeline.hpp reads their typed weights views).
    const nn::Linear<T>* embedding() const { return embedding_.get(); }  // null without motion embeddings
    const nn::LSTM<T>& lstm() const { return *lstm_; }
    const nn::Linear<T>& head() const { return *head_; }

    bool uses_motion_embedding() const { return cfg_.motion_embedding; }
    int64_t latent_dim() const { return latent_dim_; }
    int64_t embedding_dim() const { return emb_dim_; }
    const SequenceConfig& config() const { return cfg_; }

private:
    SequenceConfig cfg_;
    int64_t latent_dim_, emb_dim_;
    std::unique_ptr<nn::Linear<T>> embedding_;
    std::unique_ptr<nn::LSTM<T>> lstm_;
    std::unique_ptr<nn::Linear<T>> head_;
};

template <class T>
class SequenceModel : public ModelBase<T> {
public:
    static constexpr const char* kKind = "sequence_model";

    // latent_dim: D of the sparse encoder (ModelConfig::sparse.d_model).
    SequenceModel(const ModelConfig& m, uint64_t seed) : ModelBase<T>(kKind, seed), layers_(this->store(), "", m) {
        this->finish_construction();
    }
    explicit SequenceModel(const Config& c) : SequenceModel(c.model, c.seed) {}

    // x: [B, S, 54]; latents: [B, S, D] (undefined for the ablation) -> [B, S, 132]
    Var<T> forward(const Var<T>& x, const Var<T>& latents = Var<T>()) const { return layers_.forward(x, latents); }

    // Inference (no recording, eval mode for the call): x [B, S, 54], latents [B, S, D] (undefined for the
    // ablation) -> [B, S, 132]. The causal prediction of a window's last frame is row S - 1.
    Tensor<T> infer(const Tensor<T>& x, const Tensor<T>& latents = Tensor<T>()) const {
        NoGradGuard no_grad;
        TrainingModeGuard<T> eval(this->store(), false);
        return forward(Var<T>::constant(x), latents.defined() ? Var<T>::constant(latents) : Var<T>()).value();
    }

    // The layers (runtime/pipeline.hpp).
    const nn::Linear<T>* embedding() const { return layers_.embedding(); }
    const nn::LSTM<T>& lstm() const { return layers_.lstm(); }
    const nn::Linear<T>& head() const { return layers_.head(); }

    bool uses_motion_embedding() const { return layers_.uses_motion_embedding(); }
    int64_t latent_dim() const { return layers_.latent_dim(); }
    int64_t embedding_dim() const { return layers_.embedding_dim(); }
    const SequenceConfig& config() const { return layers_.config(); }

private:
    SequenceLayers<T> layers_;
};

}  // namespace sparsepose::model
