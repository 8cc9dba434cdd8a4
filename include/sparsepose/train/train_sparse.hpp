#pragma once
// Stage 2: the sparse motion encoder (paper Section 3.3, Eq. 11-13), trained against the FROZEN motion
// prior of a finished prior run (--prior RUN_DIR): its parameters are frozen (no gradient, not in the
// optimizer) and its store is in eval mode (no dropout) for the whole stage.
//
//   windows: as the prior stage; augmentation: yaw and horizontal offset (the sparse encoder sees raw,
//            un-normalized global positions), applied to the sparse signals and the true motion alike
//   input: sparse [B, L, 54] (raw);  target: the frozen full encoder's latent of the true motion rot6d of
//          the same window (sparse_latent), optionally its reconstruction through the frozen decoder
//          (sparse_recon), and the CLIP terms (Eq. 12-13) when a CLIP targets file is given
//   objective: model::sparse_objective.  Init: derive_seed(seed, "init/sparse").
// The prior run must match the config: same window, same model.prior sizes (the config's
// model.sparse.d_model equals model.prior.d_model by the config's own rule), same body.
#include <memory>

#include "../body/skeleton.hpp"
#include "../model/clip_targets.hpp"
#include "../model/losses.hpp"
#include "../model/model_io.hpp"
#include "../model/motion_prior.hpp"
#include "../model/sparse_encoder.hpp"
#include "augment.hpp"
#include "run_dir.hpp"
#include "seeds.hpp"
#include "stage_data.hpp"
#include "trainer.hpp"

namespace sparsepose::train {

// Checks that a finished run's stored config agrees with this run's config on `what` (JSON of the part).
inline void check_run_matches(const RunModel& run, const std::string& option, const model::Config& config) {
    const std::string cfg = config.file.empty() ? std::string("the config") : config.file;
    if (run.config.window != config.window)
        fail(option, " ", run.dir, " was trained with window ", run.config.window, " but ", cfg, " says window ",
             config.window);
    if (run.config.body != config.body)
        fail(option, " ", run.dir, " was trained with body '", body::body_model_name(run.config.body), "' but ", cfg,
             " says '", body::body_model_name(config.body), "'");
}

// Throws unless a finished prior run fits the config (window, body, model.prior sizes).
inline void check_prior_run(const RunModel& run, const std::string& option, const model::Config& config) {
    check_run_matches(run, option, config);
    if (run.config.model.prior_type != config.model.prior_type)
        fail(option, " ", run.dir, " is a ", model::prior_type_name(run.config.model.prior_type), " prior but ",
             config.file.empty() ? std::string("the config") : config.file, " says model.prior_type ",
             model::prior_type_name(config.model.prior_type));
    if (model::to_json(run.config.model.prior) != model::to_json(config.model.prior))
        fail(option, " ", run.dir, " was trained with model.prior ", model::to_json(run.config.model.prior).dump(), " but ",
             config.file.empty() ? std::string("the config") : config.file, " says model.prior ",
             model::to_json(config.model.prior).dump());
}

// The frozen motion prior of a finished prior run, checked against the config.
inline std::unique_ptr<model::MotionPrior<Real>> load_frozen_prior(const RunModel& run, const std::string& option,
                                                                   const model::Config& config) {
    check_prior_run(run, option, config);
    auto prior = std::make_unique<model::MotionPrior<Real>>(run.config.model, run.config.window, 0);
    model::load_model(run.path, *prior);
    prior->freeze();
    prior->set_training(false);
    return prior;
}

class SparseTask : public StageTask {
public:
    SparseTask(const model::Config& config, const StageConfig& stage, const StageData& data, const RunModel& prior_run,
               const model::ClipTargets* clip)
        : config_(config), stage_(stage), data_(data), clip_(clip), skeleton_(body::Skeleton::make(config.body)),
          prior_(load_frozen_prior(prior_run, "--prior", config)),
          encoder_(config.model, config.window, derive_seed(config.seed, "init/sparse")) {
        if (clip_) clip_->check_dim(config.model.prior.d_model);
    }

    Stage stage() const override { return Stage::sparse; }
    model::ModelBase<Real>& model() override { return encoder_; }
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

private:
    model::LossTerms<Real> objective(const data::Batch& b, bool validation) const {
        model::ClipBatch<Real> cb;
        if (clip_) cb = clip_->batch<Real>(data_.clip_windows(validation, b));
        return model::sparse_objective(encoder_, *prior_, Var<Real>::constant(b.sparse), b.rot6d, b.real, skeleton_,
                                       config_.loss, clip_ ? &cb : nullptr);
    }

    const model::Config& config_;
    StageConfig stage_;
    const StageData& data_;
    const model::ClipTargets* clip_;
    body::Skeleton skeleton_;
    std::unique_ptr<model::MotionPrior<Real>> prior_;
    model::SparseMotionEncoder<Real> encoder_;
};

}  // namespace sparsepose::train
