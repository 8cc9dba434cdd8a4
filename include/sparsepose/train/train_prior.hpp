#pragma once
// Stage 1: the full motion prior (paper Section 3.2, Eq. 8), trained first, from scratch.
//
//   windows: L = config.window frames of the train split (stage_data.hpp), each augmented with a random
//            yaw (train/augment.hpp; a horizontal offset does not change the root-relative motion the
//            prior sees, so augment.offset_m is 0 in the shipped configs)
//   input = target: rot6d [B, L, 132];  mask: the window's real frames [B, L] (padding does not count)
//   objective: model::prior_objective (reconstruction: prior_rot, prior_pos, prior_vel; + CLIP terms
//              Eq. 9-10 when a CLIP targets file is given and has rows for the batch's windows)
// Nothing is frozen. Parameter init: MotionPrior seeded with derive_seed(seed, "init/prior").
#include <memory>

#include "../body/skeleton.hpp"
#include "../model/clip_targets.hpp"
#include "../model/losses.hpp"
#include "../model/motion_prior.hpp"
#include "augment.hpp"
#include "seeds.hpp"
#include "stage_data.hpp"
#include "trainer.hpp"

namespace sparsepose::train {

class PriorTask : public StageTask {
public:
    PriorTask(const model::Config& config, const StageConfig& stage, const StageData& data, const model::ClipTargets* clip)
        : config_(config), stage_(stage), data_(data), clip_(clip), skeleton_(body::Skeleton::make(config.body)),
          prior_(config.model, config.window, derive_seed(config.seed, "init/prior")) {
        if (clip_) clip_->check_dim(config.model.prior.d_model);
    }

    Stage stage() const override { return Stage::prior; }
    model::ModelBase<Real>& model() override { return prior_; }
    int64_t num_windows(bool validation) const override { return data_.num_windows(validation); }

    model::LossTerms<Real> train_loss(const std::vector<int64_t>& ids, size_t first, size_t count, WindowDraws& draws) override {
        data::Batch b = data_.batch(false, ids, first, count);
        for (int64_t i = 0; i < static_cast<int64_t>(count); ++i)
            augment_window(b, i, draw_augment(draws[static_cast<size_t>(i)], stage_.augment), data_.rest_pelvis());
        return objective(b, false);
    }
    model::LossTerms<Real> validation_loss(const std::vector<int64_t>& ids, size_t first, size_t count) override {
        return objective(data_.batch(true, ids, first, count), true);
    }

    const model::MotionPrior<Real>& prior() const { return prior_; }

private:
    model::LossTerms<Real> objective(const data::Batch& b, bool validation) const {
        model::ClipBatch<Real> cb;
        if (clip_) cb = clip_->batch<Real>(data_.clip_windows(validation, b));
        return model::prior_objective(prior_, Var<Real>::constant(b.rot6d), b.real, skeleton_, config_.loss,
                                      clip_ ? &cb : nullptr);
    }

    const model::Config& config_;
    StageConfig stage_;
    const StageData& data_;
    const model::ClipTargets* clip_;
    body::Skeleton skeleton_;
    model::MotionPrior<Real> prior_;
};

}  // namespace sparsepose::train
