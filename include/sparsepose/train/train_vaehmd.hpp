#pragma once
// The VAE-HMD baseline's two training phases (model/vae_hmd.hpp; docs/vaehmd.md), through the shared
// training loop (trainer.hpp) like our stages:
//
//   vaehmd_pose (`train vaehmd-pose`): the pose VAE on single full poses of the train split
//     windows: 1 frame (every window_stride-th frame of every sequence), root yaw-augmented
//     input = target: rot6d [B, 132]
//     objective: model::vaehmd_objective (2500 pos + 100 rot + beta KL).  Init: derive_seed(seed, "init/vaehmd_pose").
//   vaehmd (`train vaehmd --prior RUN`): the window encoder under the pose VAE's decoder of a finished
//     vaehmd_pose run, copied and FROZEN (not trained, not in the optimizer; its dropout stays active while
//     training, as in the reference)
//     windows: W = model.vaehmd.window frames ending at every window_stride-th frame (start-padded by
//              repeating frame 0, as the sequence stage), yaw-augmented (no offset: Eq. 4-7 removes it)
//     input: x = the window's sparse signals, rotated, then normalized (Eq. 4-7)   [B, W, 54]
//     target: the LAST frame's rot6d [B, 132] (root rotated by the same yaw)
//     objective: model::vaehmd_objective.  Init: derive_seed(seed, "init/vaehmd").
// The --prior run must be a finished vaehmd_pose run of the same body and the same latent / hidden /
// blocks (the decoder's shapes); window, dropout and beta may differ (they do not shape the decoder).
#include <memory>

#include "../body/skeleton.hpp"
#include "../data/sparse_signals.hpp"
#include "../model/model_io.hpp"
#include "../model/vae_hmd.hpp"
#include "../model/vae_hmd_losses.hpp"
#include "augment.hpp"
#include "run_dir.hpp"
#include "seeds.hpp"
#include "stage_data.hpp"
#include "trainer.hpp"

namespace sparsepose::train {

// The frames a VAE-HMD phase reads per training window.
inline int64_t vaehmd_stage_window(Stage stage, const model::Config& config) {
    return stage == Stage::vaehmd_pose ? 1 : model::vaehmd_config(config).window;
}

// Throws unless a finished vaehmd_pose run's decoder fits the config (body, latent, hidden, blocks).
inline void check_vaehmd_pose_run(const RunModel& run, const std::string& option, const model::Config& config) {
    const std::string cfg = config.file.empty() ? std::string("the config") : config.file;
    const model::VaeHmdConfig& want = model::vaehmd_config(config);
    if (!run.config.model.vaehmd) fail(option, " ", run.dir, ": its stored config has no model.vaehmd");
    const model::VaeHmdConfig& got = *run.config.model.vaehmd;
    if (run.config.body != config.body)
        fail(option, " ", run.dir, " was trained with body '", body::body_model_name(run.config.body), "' but ", cfg,
             " says '", body::body_model_name(config.body), "'");
    auto check = [&](const char* key, int64_t a, int64_t b) {
        if (a != b)
            fail(option, " ", run.dir, " is a pose VAE with model.vaehmd.", key, " ", a, " but ", cfg, " says ", key, " ", b,
                 " (the frozen decoder must have the config's sizes)");
    };
    check("latent", got.latent, want.latent);
    check("hidden", got.hidden, want.hidden);
    check("blocks", got.blocks, want.blocks);
}

class VaeHmdPoseTask : public StageTask {
public:
    VaeHmdPoseTask(const model::Config& config, const StageConfig& stage, const StageData& data)
        : config_(config), stage_(stage), data_(data), skeleton_(body::Skeleton::make(config.body)),
          model_(model::vaehmd_config(config), derive_seed(config.seed, "init/vaehmd_pose")) {
        if (data.window() != 1) fail("VaeHmdPoseTask: the data must be cut into 1-frame windows, got ", data.window());
    }

    Stage stage() const override { return Stage::vaehmd_pose; }
    model::ModelBase<Real>& model() override { return model_; }
    int64_t num_windows(bool validation) const override { return data_.num_windows(validation); }

    model::LossTerms<Real> train_loss(const std::vector<int64_t>& ids, size_t first, size_t count, WindowDraws& draws) override {
        data::Batch b = data_.batch(false, ids, first, count);
        for (int64_t i = 0; i < static_cast<int64_t>(count); ++i)
            augment_window(b, i, draw_augment(draws[static_cast<size_t>(i)], stage_.augment), data_.rest_pelvis());
        return objective(b);
    }
    model::LossTerms<Real> validation_loss(const std::vector<int64_t>& ids, size_t first, size_t count) override {
        return objective(data_.batch(true, ids, first, count));
    }

private:
    model::LossTerms<Real> objective(const data::Batch& b) const {
        const Tensor<Real> pose = b.rot6d.reshape(Shape{b.rot6d.dim(0), model::kPoseDim});  // [B, 1, 132] -> [B, 132]
        return model::vaehmd_objective(model_.forward(Var<Real>::constant(pose)), pose, skeleton_,
                                       model_.config().beta);
    }

    const model::Config& config_;
    StageConfig stage_;
    const StageData& data_;
    body::Skeleton skeleton_;
    model::VaeHmdPose<Real> model_;
};

class VaeHmdTask : public StageTask {
public:
    VaeHmdTask(const model::Config& config, const StageConfig& stage, const StageData& data, const RunModel& pose_run)
        : config_(config), stage_(stage), data_(data), skeleton_(body::Skeleton::make(config.body)),
          model_(model::vaehmd_config(config), derive_seed(config.seed, "init/vaehmd")) {
        check_vaehmd_pose_run(pose_run, "--prior", config);
        if (data.window() != model_.window())
            fail("VaeHmdTask: the data windows have ", data.window(), " frames, the model reads ", model_.window());
        model::VaeHmdPose<Real> pose(*pose_run.config.model.vaehmd, 0);
        model::load_model(pose_run.path, pose);
        model_.load_decoder_from(pose);
        model_.freeze_decoder();
    }

    Stage stage() const override { return Stage::vaehmd; }
    model::ModelBase<Real>& model() override { return model_; }
    int64_t num_windows(bool validation) const override { return data_.num_windows(validation); }

    model::LossTerms<Real> train_loss(const std::vector<int64_t>& ids, size_t first, size_t count, WindowDraws& draws) override {
        data::Batch b = data_.batch(false, ids, first, count);
        for (int64_t i = 0; i < static_cast<int64_t>(count); ++i) {
            WindowAugment a = draw_augment(draws[static_cast<size_t>(i)], stage_.augment);
            a.dx = a.dz = 0.0;  // the normalization removes an offset (train_config.hpp refuses offset_m)
            augment_window(b, i, a, data_.rest_pelvis());
        }
        return objective(b);
    }
    model::LossTerms<Real> validation_loss(const std::vector<int64_t>& ids, size_t first, size_t count) override {
        return objective(data_.batch(true, ids, first, count));
    }

private:
    model::LossTerms<Real> objective(const data::Batch& b) const {
        const int64_t B = b.sparse.dim(0), W = b.sparse.dim(1);
        Tensor<Real> x = b.sparse.clone();
        data::normalize_global_positions(x, data::SignalLayout::paper);  // Eq. 4-7
        Tensor<Real> last(Shape{B, model::kPoseDim});  // the window's last frame is the target
        for (int64_t i = 0; i < B; ++i)
            std::copy(b.rot6d.data() + (i * W + W - 1) * model::kPoseDim, b.rot6d.data() + (i * W + W) * model::kPoseDim,
                      last.data() + i * model::kPoseDim);
        return model::vaehmd_objective(model_.forward(Var<Real>::constant(x)), last, skeleton_, model_.config().beta);
    }

    const model::Config& config_;
    StageConfig stage_;
    const StageData& data_;
    body::Skeleton skeleton_;
    model::VaeHmd<Real> model_;
};

}  // namespace sparsepose::train
