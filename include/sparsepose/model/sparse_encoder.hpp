#pragma once
// SparseMotionEncoder: the sparse motion encoder (paper Section 3.3): the full motion encoder's
// architecture over the 54-d sparse motion signals X_t (Eq. 2; raw, un-normalized global positions),
// predicting the motion latent M* of the same window in the prior's latent space.
//
// Shapes: sparse [B, T, 54] (T <= window)  ->  M* [B, D]
//   sequence_latents(sparse [N, 54]) -> [N, D]: M*_t for every frame t of one sequence, each over the
//   window of frames t - window + 1 .. t with the start padded by repeating frame 0 (docs/design.md), in eval
//   mode and without recording (the sequence stage precomputes these; evaluation runs the same).
// Parameters: input.weight [D, 54], input.bias, latent_token, encoder.layers.<i>.* (MotionEncoder).
#include <algorithm>
#include <memory>

#include "../data/causal_windows.hpp"
#include "../data/sparse_signals.hpp"
#include "config.hpp"
#include "model_base.hpp"
#include "motion_encoder.hpp"

namespace sparsepose::model {

inline constexpr int64_t kSparseDim = data::kSparseSignalSize;  // 54

template <class T>
class SparseMotionEncoder : public ModelBase<T> {
public:
    static constexpr const char* kKind = "sparse_encoder";

    SparseMotionEncoder(const ModelConfig& m, int64_t window, uint64_t seed) : ModelBase<T>(kKind, seed), cfg_(m.sparse) {
        encoder_ = std::make_unique<MotionEncoder<T>>(this->store(), "", kSparseDim, m.sparse, window);
        this->finish_construction();
    }
    explicit SparseMotionEncoder(const Config& c) : SparseMotionEncoder(c.model, c.window, c.seed) {}

    // sparse: [B, T, 54] -> [B, D]
    Var<T> forward(const Var<T>& sparse) const { return encoder_->forward(sparse); }

    // Inference (no recording, eval mode for the call): sparse [B, T, 54] -> M* [B, D].
    Tensor<T> infer(const Tensor<T>& sparse) const {
        NoGradGuard no_grad;
        TrainingModeGuard<T> eval(this->store(), false);
        return forward(Var<T>::constant(sparse)).value();
    }

    // sparse: [N, 54] (one sequence) -> [N, D]; `batch` windows per forward pass.
    Tensor<T> sequence_latents(const Tensor<T>& sparse, int64_t batch = 64) const {
        if (sparse.rank() != 2 || sparse.dim(1) != kSparseDim || sparse.dim(0) < 1)
            fail("SparseMotionEncoder::sequence_latents: needs one sequence [N, 54] with N >= 1, got ", sparse.shape().str());
        if (batch < 1) fail("SparseMotionEncoder::sequence_latents: batch must be >= 1, got ", batch);
        NoGradGuard no_grad;
        TrainingModeGuard<T> eval(this->store(), false);
        const int64_t N = sparse.dim(0), W = window(), D = d_model();
        Tensor<T> out(Shape{N, D});
        for (int64_t first = 0; first < N; first += batch) {
            const int64_t nb = std::min(batch, N - first);
            const Tensor<T> x = data::causal_windows(sparse, first, nb, W);  // [nb, W, 54]
            Var<T> m = forward(Var<T>::constant(x));
            std::copy(m.value().data(), m.value().data() + nb * D, out.data() + first * D);
        }
        return out;
    }

    const MotionEncoder<T>& encoder() const { return *encoder_; }
    int64_t window() const { return encoder_->window(); }
    int64_t d_model() const { return cfg_.d_model; }
    const TransformerConfig& config() const { return cfg_; }

private:
    TransformerConfig cfg_;
    std::unique_ptr<MotionEncoder<T>> encoder_;
};

}  // namespace sparsepose::model
