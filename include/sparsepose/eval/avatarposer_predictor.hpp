#pragma once
// The causal predictor of a trained AvatarPoser baseline (model/avatarposer.hpp), for eval::evaluate:
//
//   x   = normalized X (Eq. 4-7) of the whole sequence                               [N, 54]
//   for frame t: the window of frames t-T+1..t, the start padded by repeating frame 0 (as the
//   windows it was trained on, train/stage_data.hpp, and as SequenceModelPredictor pads)  [B, T, 54]
//   R_t = Gram-Schmidt(AvatarPoser(window))                                          [B, 22, 3, 3]
// batched over B frames, eval mode (no dropout), NoGradGuard. Frame t reads frames <= t only.
// (The official test code instead feeds the first T-1 frames the shorter windows [0, t]; padding keeps
// every window at the trained length and the batch rectangular.)
#include <algorithm>

#include "../core/error.hpp"
#include "../core/tape.hpp"
#include "../data/causal_windows.hpp"
#include "../data/sparse_signals.hpp"
#include "../model/avatarposer.hpp"
#include "evaluate.hpp"

namespace sparsepose::eval {

template <class T>
class AvatarPoserPredictor {
public:
    // The model is borrowed: it must outlive the predictor.
    explicit AvatarPoserPredictor(const model::AvatarPoser<T>& m, int64_t batch = 256) : model_(&m), batch_(batch) {
        if (batch < 1) fail("eval: batch must be >= 1, got ", batch);
    }

    // sparse_raw [N, 54] raw signals -> [N, 132] raw 6D
    Tensor<T> predict_6d(const Tensor<float>& sparse_raw) const {
        if (sparse_raw.rank() != 2 || sparse_raw.dim(1) != data::kSparseDim || sparse_raw.dim(0) < 1)
            fail("eval: sparse signals must be [N, 54] with N >= 1, got ", sparse_raw.shape().str());
        const int64_t n = sparse_raw.dim(0), W = model_->window(), F = data::kSparseDim, P = model::kPoseDim;
        Tensor<T> x(Shape{n, F});
        for (int64_t i = 0; i < n * F; ++i) x[i] = static_cast<T>(sparse_raw[i]);
        data::normalize_global_positions(x, data::SignalLayout::paper);  // Eq. 4-7 (per frame)
        NoGradGuard no_grad;
        model::TrainingModeGuard<T> eval_mode(model_->store(), false);
        Tensor<T> out(Shape{n, P});
        for (int64_t first = 0; first < n; first += batch_) {
            const int64_t nb = std::min(batch_, n - first);
            const Tensor<T> xb = data::causal_windows(x, first, nb, W);  // [nb, W, 54]
            const Var<T> y = model_->forward(Var<T>::constant(xb));  // [nb, 132]
            std::copy(y.value().data(), y.value().data() + nb * P, out.data() + first * P);
        }
        return out;
    }

    Tensor<double> operator()(const EvalSequence& s) const {
        const Tensor<T> x6 = predict_6d(s.sparse);
        return rot6d_to_rotations(x6.data(), x6.dim(0));
    }

private:
    const model::AvatarPoser<T>* model_;
    int64_t batch_;
};

}  // namespace sparsepose::eval
