#pragma once
// The causal predictor of the VAE-HMD baseline (model/vae_hmd.hpp; `sparsepose eval --run RUN_DIR` of a
// `train vaehmd` run):
//   for frame t:  x   = normalized X (Eq. 4-7) of frames t-W+1..t, the start padded by repeating frame 0
//                       (as SequenceModelPredictor, evaluate.hpp)                        [B, W, 54]
//                 z   = mu (default), or mu + exp(logvar / 2) eps with `sample_z` (the paper code's
//                       test-time sampling, eval --sample-z)
//                 R_t = Gram-Schmidt(decoder(z))                                          [22, 3, 3]
//   batched over B frames, eval mode (no dropout), NoGradGuard. Frame t reads frames <= t only.
// Sampling is reproducible: eps of sequence s, frame t is the t-th draw (L normals each) of
// Rng(derive_seed(seed, "eval/vaehmd/" + s's name)), independent of the batch size and the thread count.
#include <algorithm>
#include <string>

#include "../core/rng.hpp"
#include "../core/tape.hpp"
#include "../data/causal_windows.hpp"
#include "../data/sparse_signals.hpp"
#include "../model/vae_hmd.hpp"
#include "../train/seeds.hpp"
#include "evaluate.hpp"

namespace sparsepose::eval {

template <class T>
class VaeHmdPredictor {
public:
    // The model is borrowed: it must outlive the predictor.
    VaeHmdPredictor(const model::VaeHmd<T>& m, bool sample_z = false, uint64_t seed = 1, int64_t batch = 256)
        : m_(&m), sample_(sample_z), seed_(seed), batch_(batch) {
        if (batch < 1) fail("eval: batch must be >= 1, got ", batch);
    }

    // Raw 6D output for every frame of one sequence: sparse_raw [N, 54] -> [N, 132]. `name` seeds the sampling.
    Tensor<T> predict_6d(const Tensor<float>& sparse_raw, const std::string& name) const {
        if (sparse_raw.rank() != 2 || sparse_raw.dim(1) != data::kSparseDim || sparse_raw.dim(0) < 1)
            fail("eval: sparse signals must be [N, 54] with N >= 1, got ", sparse_raw.shape().str());
        const int64_t n = sparse_raw.dim(0), W = m_->window(), F = data::kSparseDim, L = m_->config().latent;
        Tensor<T> x(Shape{n, F});
        for (int64_t i = 0; i < n * F; ++i) x[i] = static_cast<T>(sparse_raw[i]);
        data::normalize_global_positions(x, data::SignalLayout::paper);  // Eq. 4-7
        Rng rng(train::derive_seed(seed_, "eval/vaehmd/" + name));
        NoGradGuard no_grad;
        model::TrainingModeGuard<T> eval_mode(m_->store(), false);
        Tensor<T> out(Shape{n, model::kPoseDim});
        for (int64_t first = 0; first < n; first += batch_) {
            const int64_t nb = std::min(batch_, n - first);
            const Tensor<T> xb = data::causal_windows(x, first, nb, W);  // [nb, W, 54]
            Tensor<T> eps;
            if (sample_) {
                eps = Tensor<T>(Shape{nb, L});
                for (int64_t i = 0; i < nb * L; ++i) eps[i] = static_cast<T>(rng.normal());
            }
            const model::VaeHmdOutput<T> o = m_->forward(Var<T>::constant(xb), sample_ ? &eps : nullptr);
            std::copy(o.recon.value().data(), o.recon.value().data() + nb * model::kPoseDim,
                      out.data() + first * model::kPoseDim);
        }
        return out;
    }

    Tensor<double> operator()(const EvalSequence& s) const {
        const Tensor<T> x6 = predict_6d(s.sparse, s.name);
        return rot6d_to_rotations(x6.data(), x6.dim(0));
    }

private:
    const model::VaeHmd<T>* m_;
    bool sample_;
    uint64_t seed_;
    int64_t batch_;
};

}  // namespace sparsepose::eval
