#pragma once
// Stage 3: the LSTM sequence model (paper Section 3.4, Eq. 14-15), trained with the motion prior and the
// sparse encoder FROZEN (--prior RUN_DIR for the motion loss's full encoder, --sparse RUN_DIR for the
// motion embeddings; the No Motion Prior ablation, model.sequence.motion_embedding = false, needs no
// sparse run, and no prior run either when loss.motion = 0).
//
//   windows: S = config.window frames of the train split, each augmented with one of the K cached yaw
//            angles (k drawn uniformly; K = latent_yaw_copies, 1 without yaw augmentation; no offset:
//            see train_config.hpp)
//   x        = the sparse signals of the window, rotated, then normalized (Eq. 4-7)   [B, S, 54]
//   latents  = the cached M*_t of every frame of the window, same yaw copy           [B, S, D]
//   truth    = rot6d of the window, root rotated by the same yaw                       [B, S, 132]
//   objective: model::sequence_objective (Eq. 15; warm-up and padded frames do not count; the motion
//              loss Eq. 14 through the frozen full encoder over the last min(S, W) frames)
// Init: derive_seed(seed, "init/sequence"). The latents are computed once and cached in RUN_DIR
// (train/latent_cache.hpp); validation uses yaw 0.
#include <memory>

#include "../body/skeleton.hpp"
#include "../data/sparse_signals.hpp"
#include "../model/losses.hpp"
#include "../model/model_io.hpp"
#include "../model/motion_prior.hpp"
#include "../model/sequence_model.hpp"
#include "../model/sparse_encoder.hpp"
#include "augment.hpp"
#include "latent_cache.hpp"
#include "run_dir.hpp"
#include "seeds.hpp"
#include "stage_data.hpp"
#include "train_sparse.hpp"  // load_frozen_prior, check_run_matches
#include "trainer.hpp"

namespace sparsepose::train {

// Throws unless a finished sparse run fits the config (window, body, model.sparse sizes).
inline void check_sparse_run(const RunModel& run, const std::string& option, const model::Config& config) {
    check_run_matches(run, option, config);
    if (model::to_json(run.config.model.sparse) != model::to_json(config.model.sparse))
        fail(option, " ", run.dir, " was trained with model.sparse ", model::to_json(run.config.model.sparse).dump(), " but ",
             config.file.empty() ? std::string("the config") : config.file, " says model.sparse ",
             model::to_json(config.model.sparse).dump());
}

// The frozen sparse encoder of a finished sparse run, checked against the config.
inline std::unique_ptr<model::SparseMotionEncoder<Real>> load_frozen_sparse(const RunModel& run, const std::string& option,
                                                                            const model::Config& config) {
    check_sparse_run(run, option, config);
    auto enc = std::make_unique<model::SparseMotionEncoder<Real>>(run.config.model, run.config.window, 0);
    model::load_model(run.path, *enc);
    enc->freeze();
    enc->set_training(false);
    return enc;
}

class SequenceTask : public StageTask {
public:
    // prior_run: needed when loss.motion > 0; sparse_run: needed with motion embeddings.
    SequenceTask(const model::Config& config, const StageConfig& stage, const StageData& data, const RunModel* prior_run,
                 const RunModel* sparse_run, const std::string& cache_path,
                 const std::function<void(const std::string&)>& note)
        : config_(config), stage_(stage), data_(data), skeleton_(body::Skeleton::make(config.body)),
          model_(config.model, derive_seed(config.seed, "init/sequence")) {
        if (config.loss.motion > 0) {
            if (!prior_run) fail("train seq: loss.motion = ", config.loss.motion, " needs the motion prior (--prior RUN_DIR)");
            prior_ = load_frozen_prior(*prior_run, "--prior", config);
        }
        if (model_.uses_motion_embedding()) {
            if (!sparse_run)
                fail("train seq: the model uses motion embeddings (model.sequence.motion_embedding = true) and needs the "
                     "sparse encoder (--sparse RUN_DIR)");
            auto enc = load_frozen_sparse(*sparse_run, "--sparse", config);
            const int64_t K = stage.augment.yaw ? stage.latent_yaw_copies : 1;
            cache_ = LatentCache::load_or_build(cache_path, *enc, data, K, sparse_run->crc32, note);
        }
    }

    Stage stage() const override { return Stage::sequence; }
    model::ModelBase<Real>& model() override { return model_; }
    int64_t num_windows(bool validation) const override { return data_.num_windows(validation); }

    model::LossTerms<Real> train_loss(const std::vector<int64_t>& ids, size_t first, size_t count, WindowDraws& draws) override {
        data::Batch b = data_.batch(false, ids, first, count);
        const int64_t K = stage_.augment.yaw ? stage_.latent_yaw_copies : 1;
        std::vector<int64_t> copy(count, 0);
        for (size_t i = 0; i < count; ++i) {
            if (stage_.augment.yaw) copy[i] = static_cast<int64_t>(draws[i].below(static_cast<uint64_t>(K)));
            augment_window(b, static_cast<int64_t>(i), WindowAugment{yaw_of_copy(copy[i], K), 0.0, 0.0}, data_.rest_pelvis());
        }
        return objective(b, copy, false);
    }
    model::LossTerms<Real> validation_loss(const std::vector<int64_t>& ids, size_t first, size_t count) override {
        return objective(data_.batch(true, ids, first, count), std::vector<int64_t>(count, 0), true);
    }

private:
    model::LossTerms<Real> objective(const data::Batch& b, const std::vector<int64_t>& copy, bool validation) const {
        const int64_t B = b.sparse.dim(0), S = b.sparse.dim(1);
        Tensor<Real> x = b.sparse.clone();
        data::normalize_global_positions(x, data::SignalLayout::paper);  // Eq. 4-7
        Var<Real> latents;
        if (model_.uses_motion_embedding()) {
            const int64_t D = cache_.dim();
            Tensor<Real> l(Shape{B, S, D});
            for (int64_t i = 0; i < B; ++i) {
                const data::Window& w = b.windows[static_cast<size_t>(i)];
                for (int64_t s = 0; s < S; ++s) {
                    const float* src = cache_.latent(validation, w.sequence, copy[static_cast<size_t>(i)], w.end - S + 1 + s);
                    std::copy(src, src + D, l.data() + (i * S + s) * D);
                }
            }
            latents = Var<Real>::constant(l);
        }
        return model::sequence_objective(model_, prior_ ? &prior_->encoder() : nullptr, Var<Real>::constant(x), latents,
                                         b.rot6d, b.real, skeleton_, config_.loss);
    }

    const model::Config& config_;
    StageConfig stage_;
    const StageData& data_;
    body::Skeleton skeleton_;
    model::SequenceModel<Real> model_;
    std::unique_ptr<model::MotionPrior<Real>> prior_;
    LatentCache cache_;
};

}  // namespace sparsepose::train
