#pragma once
// Table 4 "With Finetuned Motion Prior": the sequence stage with the sparse motion encoder TRAINED
// together with the sequence model (train.sequence.finetune_sparse = true), instead of frozen with its
// latents cached (train_sequence.hpp). The encoder starts from the finished sparse run (--sparse); the
// sequence model starts from the same init as the frozen-encoder run (derive_seed(seed, "init/sequence"),
// the same draws in the same order), so the two rows differ only in the encoder being trained.
//
//   model:   FinetuneSequenceModel, one store: "sequence.<SequenceModel names>" then "sparse.<SparseMotionEncoder
//            names>", one optimizer over both
//   windows: as the sequence stage (S frames, yaw copy k of K drawn per window, no offset)
//   latents: M*_t for every frame t of the window computed in the step, with gradients: the encoder over
//            the raw sparse frames t - W + 1 .. t (start padded by frame 0, as SparseMotionEncoder::
//            sequence_latents), rotated by the window's yaw                         [B * S, W, 54] -> [B, S, D]
//   objective: model::sequence_objective (Eq. 15) on the sequence layers with those latents
// Cost: B * S encoder passes per step (S = 60 times the sparse stage's per window) and their activations
// in memory (about 0.7 MB per pass for the small config: 2.7 GB at batch 64), so the shipped configs keep
// the sequence stage's batch and the run is slow; there is no latent cache.
//
// What the run directory holds when done (so eval and export read it like any sequence run):
//   RUN_DIR/model.safetensors                    the sequence model alone (kind sequence_model), its
//                                                "sparse_model_crc32" = the finetuned encoder's file
//   RUN_DIR/sparse_finetuned/model.safetensors   the finetuned sparse encoder (kind sparse_encoder)
//   RUN_DIR/run.json "finetuned_sparse"          "sparse_finetuned": eval's resolve_sparse_run uses it
// The checkpoints hold the combined model (kind sequence_finetune), so --resume works as for any stage.
#include <memory>
#include <string>

#include "../body/skeleton.hpp"
#include "../data/sparse_signals.hpp"
#include "../model/losses.hpp"
#include "../model/model_io.hpp"
#include "../model/motion_encoder.hpp"
#include "../model/motion_prior.hpp"
#include "../model/sequence_model.hpp"
#include "../model/sparse_encoder.hpp"
#include "augment.hpp"
#include "run_dir.hpp"
#include "seeds.hpp"
#include "stage_data.hpp"
#include "train_sequence.hpp"
#include "trainer.hpp"

namespace sparsepose::train {

inline constexpr const char* kFinetunedSparseDir = "sparse_finetuned";

// Copies every parameter of `from` named N into `to`'s parameter prefix + N (shapes must agree).
template <class T>
void copy_parameters(const nn::ParameterStore<T>& from, const std::string& from_prefix, nn::ParameterStore<T>& to,
                     const std::string& to_prefix) {
    for (const auto& p : from.entries()) {
        if (p.name.compare(0, from_prefix.size(), from_prefix) != 0) continue;
        const std::string name = to_prefix + p.name.substr(from_prefix.size());
        nn::Parameter<T>& q = to.get(name);
        if (q.value.shape() != p.value.shape())
            fail("copy_parameters: ", p.name, " ", p.value.shape().str(), " does not fit ", name, " ", q.value.shape().str());
        q.value.copy_from(p.value);
    }
}

class FinetuneSequenceModel : public model::ModelBase<Real> {
public:
    static constexpr const char* kKind = "sequence_finetune";

    FinetuneSequenceModel(const model::ModelConfig& m, int64_t window, uint64_t seed) : model::ModelBase<Real>(kKind, seed) {
        if (!m.sequence.motion_embedding)
            fail("train seq: train.sequence.finetune_sparse needs motion embeddings (model.sequence.motion_embedding = true)");
        sequence_ = std::make_unique<model::SequenceLayers<Real>>(this->store(), "sequence.", m);
        sparse_ = std::make_unique<model::MotionEncoder<Real>>(this->store(), "sparse.", model::kSparseDim, m.sparse, window);
        this->finish_construction();
    }
    const model::SequenceLayers<Real>& sequence() const { return *sequence_; }
    const model::MotionEncoder<Real>& sparse() const { return *sparse_; }

private:
    std::unique_ptr<model::SequenceLayers<Real>> sequence_;
    std::unique_ptr<model::MotionEncoder<Real>> sparse_;
};

class FinetuneTask : public StageTask {
public:
    FinetuneTask(const model::Config& config, const StageConfig& stage, const StageData& data, const RunModel* prior_run,
                 const RunModel& sparse_run)
        : config_(config), stage_(stage), data_(data), skeleton_(body::Skeleton::make(config.body)),
          model_(config.model, config.window, derive_seed(config.seed, "init/sequence")) {
        if (config.loss.motion > 0) {
            if (!prior_run) fail("train seq: loss.motion = ", config.loss.motion, " needs the motion prior (--prior RUN_DIR)");
            prior_ = load_frozen_prior(*prior_run, "--prior", config);
        }
        check_sparse_run(sparse_run, "--sparse", config);
        model::SparseMotionEncoder<Real> start(sparse_run.config.model, sparse_run.config.window, 0);
        model::load_model(sparse_run.path, start);
        copy_parameters(start.store(), "", model_.store(), "sparse.");
    }

    Stage stage() const override { return Stage::sequence; }
    model::ModelBase<Real>& model() override { return model_; }
    int64_t num_windows(bool validation) const override { return data_.num_windows(validation); }

    model::LossTerms<Real> train_loss(const std::vector<int64_t>& ids, size_t first, size_t count, WindowDraws& draws) override {
        data::Batch b = data_.batch(false, ids, first, count);
        const int64_t K = stage_.augment.yaw ? stage_.latent_yaw_copies : 1;
        std::vector<double> yaw(count, 0.0);
        for (size_t i = 0; i < count; ++i) {
            if (stage_.augment.yaw) yaw[i] = yaw_of_copy(static_cast<int64_t>(draws[i].below(static_cast<uint64_t>(K))), K);
            augment_window(b, static_cast<int64_t>(i), WindowAugment{yaw[i], 0.0, 0.0}, data_.rest_pelvis());
        }
        return objective(b, yaw, false);
    }
    model::LossTerms<Real> validation_loss(const std::vector<int64_t>& ids, size_t first, size_t count) override {
        return objective(data_.batch(true, ids, first, count), std::vector<double>(count, 0.0), true);
    }

    // The finished run's files (see the header comment); `meta` is the sequence model's extra metadata.
    void write_split_models(const std::string& run_dir, std::map<std::string, std::string> meta) const {
        model::SparseMotionEncoder<Real> enc(config_.model, config_.window, 0);
        copy_parameters(model_.store(), "sparse.", enc.store(), "");
        const std::string sdir = run_dir + "/" + kFinetunedSparseDir;
        std::filesystem::create_directories(sdir);
        model::save_model(sdir + "/" + kModelFile, enc, config_, {{"stage", "sparse"}, {"finetuned_in", run_dir}});
        model::SequenceModel<Real> seq(config_.model, 0);
        copy_parameters(model_.store(), "sequence.", seq.store(), "");
        meta["sparse_model_crc32"] = std::to_string(file_crc32(sdir + "/" + kModelFile));
        meta["finetuned_sparse"] = kFinetunedSparseDir;
        model::save_model(run_dir + "/" + kModelFile, seq, config_, meta);
        nlohmann::json run = read_json_file(run_dir + "/" + kRunFile);
        run["finetuned_sparse"] = kFinetunedSparseDir;
        write_text_atomic(run_dir + "/" + kRunFile, run.dump(2) + "\n");
    }

private:
    model::LossTerms<Real> objective(const data::Batch& b, const std::vector<double>& yaw, bool validation) const {
        const int64_t B = b.sparse.dim(0), S = b.sparse.dim(1), W = config_.window, C = model::kSparseDim;
        Tensor<Real> x = b.sparse.clone();
        data::normalize_global_positions(x, data::SignalLayout::paper);  // Eq. 4-7
        // The encoder input of every frame's latent: the raw sparse frames t - W + 1 .. t of its sequence.
        Tensor<Real> enc_in(Shape{B * S, W, C});
        const auto& seqs = data_.sequences(validation);
        for (int64_t i = 0; i < B; ++i) {
            const data::Window& w = b.windows[static_cast<size_t>(i)];
            const data::ArrayView& src = seqs[static_cast<size_t>(w.sequence)].array("sparse");
            for (int64_t s = 0; s < S; ++s) {
                float* dst = enc_in.data() + (i * S + s) * W * C;
                const int64_t t = std::max<int64_t>(w.end - S + 1 + s, 0);
                for (int64_t k = 0; k < W; ++k) {
                    const int64_t f = std::max<int64_t>(t - (W - 1) + k, 0);
                    std::copy(src.data() + f * C, src.data() + (f + 1) * C, dst + k * C);
                }
                augment_sparse(dst, W, WindowAugment{yaw[static_cast<size_t>(i)], 0.0, 0.0});
            }
        }
        const Var<Real> latents = reshape(model_.sparse().forward(Var<Real>::constant(enc_in)), Shape{B, S, model_.sparse().d_model()});
        return model::sequence_objective(model_.sequence(), prior_ ? &prior_->encoder() : nullptr, Var<Real>::constant(x),
                                         latents, b.rot6d, b.real, skeleton_, config_.loss);
    }

    const model::Config& config_;
    StageConfig stage_;
    const StageData& data_;
    body::Skeleton skeleton_;
    FinetuneSequenceModel model_;
    std::unique_ptr<model::MotionPrior<Real>> prior_;
};

}  // namespace sparsepose::train
