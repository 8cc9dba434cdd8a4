#pragma once
// The AvatarPoser baseline's training stage (`sparsepose train avatarposer`; model/avatarposer.hpp), through
// the shared loop (trainer.hpp: checkpoints, --resume, best-validation keep, curves). Needs no other run.
//
//   windows: T = model.avatarposer.window frames of the train split, ending at every window_stride-th
//            frame (start-padded by repeating frame 0, as every stage's windows; stage_data.hpp), each
//            rotated by a random yaw when augment.yaw (no offset: the normalization removes it)
//   x        = the sparse signals of the window, rotated, then normalized (Eq. 4-7)   [B, T, 54]
//   truth    = rot6d of the window's LAST frame, root rotated by the same yaw          [B, 132]
//   objective: model::avatarposer_objective (0.02 L1 root + L1 joints + L1 FK positions; losses.hpp)
// Init: derive_seed(seed, "init/avatarposer"). Validation: yaw 0. The padded frames only ever feed the
// input, never the loss (the predicted frame is a real frame).
#include "../body/skeleton.hpp"
#include "../data/sparse_signals.hpp"
#include "../model/avatarposer.hpp"
#include "../model/losses.hpp"
#include "augment.hpp"
#include "seeds.hpp"
#include "stage_data.hpp"
#include "trainer.hpp"

namespace sparsepose::train {

class AvatarPoserTask : public StageTask {
public:
    AvatarPoserTask(const model::Config& config, const StageConfig& stage, const StageData& data)
        : stage_(stage), data_(data), skeleton_(body::Skeleton::make(config.body)),
          model_(model::AvatarPoser<Real>::require_config(config), derive_seed(config.seed, "init/avatarposer")) {
        if (data.window() != model_.window())
            fail("train avatarposer: the data's windows have ", data.window(), " frames, the model's ", model_.window());
    }

    Stage stage() const override { return Stage::avatarposer; }
    model::ModelBase<Real>& model() override { return model_; }
    int64_t num_windows(bool validation) const override { return data_.num_windows(validation); }

    model::LossTerms<Real> train_loss(const std::vector<int64_t>& ids, size_t first, size_t count, WindowDraws& draws) override {
        data::Batch b = data_.batch(false, ids, first, count);
        for (size_t i = 0; i < count; ++i)
            augment_window(b, static_cast<int64_t>(i), draw_augment(draws[i], stage_.augment), data_.rest_pelvis());
        return objective(b);
    }
    model::LossTerms<Real> validation_loss(const std::vector<int64_t>& ids, size_t first, size_t count) override {
        return objective(data_.batch(true, ids, first, count));
    }

private:
    model::LossTerms<Real> objective(const data::Batch& b) const {
        const int64_t B = b.sparse.dim(0), W = b.sparse.dim(1), P = model::kPoseDim;
        Tensor<Real> x = b.sparse.clone();
        data::normalize_global_positions(x, data::SignalLayout::paper);  // Eq. 4-7
        Tensor<Real> truth(Shape{B, P});
        for (int64_t i = 0; i < B; ++i)
            std::copy(b.rot6d.data() + (i * W + W - 1) * P, b.rot6d.data() + (i * W + W) * P, truth.data() + i * P);
        return model::avatarposer_objective(model_, Var<Real>::constant(x), truth, skeleton_);
    }

    StageConfig stage_;
    const StageData& data_;
    body::Skeleton skeleton_;
    model::AvatarPoser<Real> model_;
};

}  // namespace sparsepose::train
