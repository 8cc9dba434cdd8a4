#pragma once
// ReferencePipeline: the plain per-frame streaming prediction through the models' own infer() (the naive
// path: what StreamingPipeline must reproduce, and what bench_tracker compares its speed against).
//
// Per step t (frames_seen() = t + 1 afterwards), with the windows padded at a cold start by repeating
// frame 0, exactly as eval::SequenceModelPredictor::predict_6d:
//   M*_t  = SparseMotionEncoder::infer(raw X of frames t-W+1 .. t)          [1, W, 54] -> [1, D]  (kept per frame)
//   x     = normalized X (Eq. 4-7) of frames t-S+1 .. t                      [1, S, 54]
//   lat   = M*_t' of those frames                                            [1, S, D]
//   out   = SequenceModel::infer(x, lat)[0, S - 1]                          [132] raw 6D (zero LSTM state)
// It allocates freely (tensors per call); it keeps the last max(W, S) raw frames and S latents.
#include <algorithm>
#include <vector>

#include "../core/error.hpp"
#include "../core/finite.hpp"
#include "../data/sparse_signals.hpp"
#include "model_bundle.hpp"

namespace sparsepose::runtime {

class ReferencePipeline {
public:
    explicit ReferencePipeline(const ModelBundle& bundle) : b_(bundle) {
        if (!b_.seq) fail("ReferencePipeline: the model bundle has no sequence model");
        S_ = b_.sequence_window();
        W_ = b_.sparse ? b_.encoder_window() : 0;
        D_ = b_.sparse ? b_.sparse->d_model() : 0;
        cap_ = std::max(S_, W_);
        raw_.assign(static_cast<size_t>(cap_ * F), 0.0f);
        lat_.assign(static_cast<size_t>(S_ * std::max<int64_t>(D_, 1)), 0.0f);
        out_.assign(static_cast<size_t>(model::kPoseDim), 0.0f);
    }

    void reset() { t_ = 0; }

    const float* step(const float* sparse_raw) {
        if (sparse_raw == nullptr) fail("ReferencePipeline::step: null input");
        const int64_t t = t_;
        std::copy(sparse_raw, sparse_raw + F, raw_.data() + (t % cap_) * F);
        auto raw_row = [&](int64_t frame) { return raw_.data() + (std::max<int64_t>(frame, 0) % cap_) * F; };
        if (b_.sparse) {
            Tensor<float> w(Shape{1, W_, F});
            for (int64_t k = 0; k < W_; ++k) std::copy(raw_row(t - W_ + 1 + k), raw_row(t - W_ + 1 + k) + F, w.data() + k * F);
            const Tensor<float> m = b_.sparse->infer(w);
            std::copy(m.data(), m.data() + D_, lat_.data() + (t % S_) * D_);
        }
        Tensor<float> x(Shape{1, S_, F});
        Tensor<float> lat = b_.sparse ? Tensor<float>(Shape{1, S_, D_}) : Tensor<float>();
        for (int64_t k = 0; k < S_; ++k) {
            const int64_t frame = std::max<int64_t>(t - S_ + 1 + k, 0);
            std::copy(raw_row(frame), raw_row(frame) + F, x.data() + k * F);
            if (b_.sparse) std::copy(lat_.data() + (frame % S_) * D_, lat_.data() + (frame % S_ + 1) * D_, lat.data() + k * D_);
        }
        data::normalize_global_positions(x.data(), S_, data::SignalLayout::paper);  // Eq. 4-7
        const Tensor<float> y = b_.seq->infer(x, lat);
        std::copy(y.data() + (S_ - 1) * model::kPoseDim, y.data() + S_ * model::kPoseDim, out_.data());
        ++t_;
        return out_.data();
    }

    int64_t frames_seen() const { return t_; }
    int64_t sequence_window() const { return S_; }
    int64_t encoder_window() const { return W_; }

private:
    static constexpr int64_t F = data::kSparseSignalSize;
    ModelBundle b_;
    int64_t S_ = 0, W_ = 0, D_ = 0, cap_ = 0, t_ = 0;
    std::vector<float> raw_, lat_, out_;
};

}  // namespace sparsepose::runtime
