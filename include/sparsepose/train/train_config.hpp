#pragma once
// The "train" part of a run config (docs/config.md, section `train`): one object per stage, parsed
// strictly from the raw JSON that model::parse_config keeps in Config::train.
//
//   "train": {
//     "prior":    {"epochs", "batch", "lr", "optimizer", "weight_decay", "schedule", "clip_grad_norm",
//                  "window_stride", "checkpoint_every", "validate", "keep", "augment": {"yaw", "offset_m"}},
//     "sparse":   {the same keys},
//     "sequence": {the same keys except augment.offset_m, plus "latent_yaw_copies", "finetune_sparse"},
//     "avatarposer": {the same keys except augment.offset_m}   (the AvatarPoser baseline, Table 1)
//     "vaehmd_pose", "vaehmd": {the sequence keys without its two extras} }  (the VAE-HMD baseline's
//                 two phases; optional: a config without them cannot run those stages, a clear error)
//
// Every key is optional and defaults to the paper's setting of that stage (the *_defaults() below;
// the authors' released code for the sequence model, MotionCLIP's paper_model for the
// prior). Unknown keys, wrong JSON types and impossible values are errors naming the file and the key
// path ("small.json: train.sequence.schedule.step_size: must be a positive integer, got 0").
//
// Schedules (optim/lr_schedule.hpp, evaluated per epoch):
//   {"type": "constant"}
//   {"type": "step", "step_size": N, "gamma": g}          lr(e) = lr * g^floor(e / N)   (StepLR)
//   {"type": "cosine", "t_max": N, "eta_min": x}          t_max defaults to the stage's epochs
//
// The sequence stage has no horizontal-offset augmentation: the global position normalization (Eq. 4-7)
// removes a horizontal offset from X_t exactly, and the frozen sparse encoder's latents are cached at
// `latent_yaw_copies` fixed yaw angles k 2 pi / K (no offset), from which the augmentation yaw is drawn.
#include <cmath>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "../model/config.hpp"
#include "../model/json_reader.hpp"
#include "../optim/lr_schedule.hpp"

namespace sparsepose::train {

// Our method's three stages and the baselines' stages: AvatarPoser (model/avatarposer.hpp,
// train_avatarposer.hpp) and VAE-HMD's two phases (train/train_vaehmd.hpp).
enum class Stage { prior, sparse, sequence, avatarposer, vaehmd_pose, vaehmd };

inline const char* stage_name(Stage s) {
    switch (s) {
        case Stage::prior: return "prior";
        case Stage::sparse: return "sparse";
        case Stage::sequence: return "sequence";
        case Stage::avatarposer: return "avatarposer";
        case Stage::vaehmd_pose: return "vaehmd_pose";
        case Stage::vaehmd: return "vaehmd";
    }
    return "?";
}
// "prior" | "sparse" | "seq" / "sequence" | "avatarposer" | "vaehmd-pose" / "vaehmd_pose" | "vaehmd" (the CLI
// says seq, vaehmd-pose).
inline Stage parse_stage(const std::string& s) {
    if (s == "prior") return Stage::prior;
    if (s == "sparse") return Stage::sparse;
    if (s == "seq" || s == "sequence") return Stage::sequence;
    if (s == "avatarposer") return Stage::avatarposer;
    if (s == "vaehmd-pose" || s == "vaehmd_pose") return Stage::vaehmd_pose;
    if (s == "vaehmd") return Stage::vaehmd;
    fail("unknown training stage '", s, "' (expected prior, sparse, seq, avatarposer, vaehmd-pose or vaehmd)");
}
// The stages whose inputs are already free of a horizontal offset (no augment.offset_m).
inline bool stage_without_offset(Stage s) {
    return s == Stage::sequence || s == Stage::avatarposer || s == Stage::vaehmd_pose || s == Stage::vaehmd;
}

enum class ScheduleType { constant, step, cosine };

struct ScheduleConfig {
    ScheduleType type = ScheduleType::constant;
    int64_t step_size = 15;  // step
    double gamma = 0.5;      // step
    int64_t t_max = 0;       // cosine; 0 = the stage's epochs
    double eta_min = 0.0;    // cosine
};

struct AugmentConfig {
    bool yaw = true;        // a random rotation about +Y through the origin
    double offset_m = 0.0;  // a random horizontal offset, uniform in the disc of this radius (meters)
};

struct StageConfig {
    int64_t epochs = 100;
    int64_t batch = 32;
    double lr = 1e-4;
    bool adamw = true;           // "optimizer": "adamw" | "adam"
    double weight_decay = 0.01;  // AdamW: decoupled decay; Adam: L2 added to the gradient
    ScheduleConfig schedule;
    double clip_grad_norm = 0.0;    // max global L2 norm of the gradient; 0 = off
    int64_t window_stride = 1;      // training windows end every `window_stride` frames
    int64_t checkpoint_every = 1000;  // steps; 0 = only the final checkpoint
    bool validate = true;           // a validation loss at the end of every epoch
    // Which weights become RUN_DIR/model.safetensors: the last step's ("last") or those of the epoch with
    // the lowest validation total ("best_validation"; RUN_DIR/best.json says which epoch; needs validate).
    bool keep_best = false;
    AugmentConfig augment;
    int64_t latent_yaw_copies = 8;  // sequence stage: yaw angles the sparse latents are cached at
    // sequence stage, Table 4 "With Finetuned Motion Prior": the sparse encoder (initialized from --sparse)
    // is trained with the sequence model, its latents computed per window (no cache; train_finetune.hpp)
    bool finetune_sparse = false;

    // The learning rate of epoch e (0-based).
    double lr_at(int64_t epoch) const {
        switch (schedule.type) {
            case ScheduleType::step: return optim::StepLR(lr, schedule.step_size, schedule.gamma).lr(epoch);
            case ScheduleType::cosine:
                return optim::CosineAnnealingLR(lr, schedule.t_max > 0 ? schedule.t_max : epochs, schedule.eta_min)
                    .lr(epoch);
            case ScheduleType::constant: break;
        }
        return lr;
    }
};

// The paper's settings per stage (also the defaults of absent keys).
inline StageConfig prior_defaults() {
    StageConfig c;  // MotionCLIP paper_model: AdamW lr 1e-4, batch 20
    c.epochs = 100;
    c.batch = 20;
    c.lr = 1e-4;
    c.adamw = true;
    c.weight_decay = 0.01;
    c.augment = {true, 0.0};
    return c;
}
inline StageConfig sparse_defaults() {
    StageConfig c = prior_defaults();
    c.batch = 32;
    c.augment = {true, 0.5};
    return c;
}
inline StageConfig sequence_defaults() {
    StageConfig c;  // the authors' code: Adam lr 0.002, StepLR(15, 0.5), batch 128, 150 epochs, no clipping
    c.epochs = 150;
    c.batch = 128;
    c.lr = 0.002;
    c.adamw = false;
    c.weight_decay = 0.0;
    c.schedule.type = ScheduleType::step;
    c.schedule.step_size = 15;
    c.schedule.gamma = 0.5;
    c.augment = {true, 0.0};
    c.latent_yaw_copies = 8;
    return c;
}

// AvatarPoser's official recipe (options/train_avatarposer.json, models/model_avatarposer.py): Adam lr 1e-4
// without weight decay, batch 256, window 40, no clipping; its MultiStepLR halves the rate every 60k
// iterations (an iteration schedule; ours is per epoch: the default here is constant). The official
// training has no augmentation (its random window offsets are our every-window-of-the-split); yaw is on
// by default as for the sequence stage, so the baseline is trained the same way as ours.
inline StageConfig avatarposer_defaults() {
    StageConfig c;
    c.epochs = 100;
    c.batch = 256;
    c.lr = 1e-4;
    c.adamw = false;
    c.weight_decay = 0.0;
    c.augment = {true, 0.0};
    return c;
}

// VAE-HMD (both phases): the paper code's training harness (Adam lr 0.002, StepLR(15, 0.5), 150 epochs)
// with its VAE-HMD development batch of 64.
inline StageConfig vaehmd_defaults() {
    StageConfig c = sequence_defaults();
    c.batch = 64;
    return c;
}

struct TrainConfig {
    StageConfig prior = prior_defaults();
    StageConfig sparse = sparse_defaults();
    StageConfig sequence = sequence_defaults();
    StageConfig avatarposer = avatarposer_defaults();
    std::optional<StageConfig> vaehmd_pose, vaehmd;  // only when the config has train.vaehmd_pose / vaehmd
    std::string file = "config";

    const StageConfig& stage(Stage s) const {
        switch (s) {
            case Stage::prior: return prior;
            case Stage::sparse: return sparse;
            case Stage::sequence: return sequence;
            case Stage::avatarposer: return avatarposer;
            case Stage::vaehmd_pose:
            case Stage::vaehmd: {
                const std::optional<StageConfig>& c = s == Stage::vaehmd ? vaehmd : vaehmd_pose;
                if (!c)
                    fail(file, ": train.", stage_name(s), " is missing (the settings of `sparsepose train ",
                         s == Stage::vaehmd ? "vaehmd" : "vaehmd-pose", "`: epochs, batch, lr, ...; configs/small.json has one)");
                return *c;
            }
        }
        return sequence;
    }
};

inline constexpr int64_t kMaxBatch = 65536;  // windows per batch (docs/config.md)

namespace detail {

using model::JsonObjectReader;

inline int64_t positive_int(JsonObjectReader& r, const std::string& key, int64_t fallback) {
    const int64_t v = r.integer(key, fallback);
    if (v < 1) r.fail_at(key, "must be a positive integer, got ", v);
    return v;
}
inline double nonneg_number(JsonObjectReader& r, const std::string& key, double fallback) {
    const double v = r.number(key, fallback);
    if (!std::isfinite(v) || v < 0) r.fail_at(key, "must be a finite number >= 0, got ", v);
    return v;
}

inline ScheduleConfig parse_schedule(JsonObjectReader r, const ScheduleConfig& def) {
    ScheduleConfig s = def;
    const std::string def_type = def.type == ScheduleType::step ? "step" : def.type == ScheduleType::cosine ? "cosine" : "constant";
    const std::string type = r.text("type", def_type);
    if (type == "constant") {
        s.type = ScheduleType::constant;
    } else if (type == "step") {
        s.type = ScheduleType::step;
        s.step_size = positive_int(r, "step_size", def.step_size);
        s.gamma = r.number("gamma", def.gamma);
        if (!(s.gamma > 0 && s.gamma <= 1)) r.fail_at("gamma", "must be in (0, 1], got ", s.gamma);
    } else if (type == "cosine") {
        s.type = ScheduleType::cosine;
        s.t_max = r.integer("t_max", 0);
        if (s.t_max < 0) r.fail_at("t_max", "must be >= 1 (or 0 = the stage's epochs), got ", s.t_max);
        s.eta_min = nonneg_number(r, "eta_min", 0.0);
    } else {
        r.fail_at("type", "unknown schedule '", type, "' (expected constant, step or cosine)");
    }
    r.finish();  // keys of another schedule type are unknown keys here
    return s;
}

inline StageConfig parse_stage_config(JsonObjectReader r, const StageConfig& def, Stage stage) {
    StageConfig c = def;
    c.epochs = positive_int(r, "epochs", def.epochs);
    c.batch = positive_int(r, "batch", def.batch);
    if (c.batch > kMaxBatch) r.fail_at("batch", c.batch, " is more than the limit of ", kMaxBatch, " windows");
    c.lr = r.number("lr", def.lr);
    if (!std::isfinite(c.lr) || c.lr <= 0) r.fail_at("lr", "must be a finite number > 0, got ", c.lr);
    const std::string opt = r.text("optimizer", def.adamw ? "adamw" : "adam");
    if (opt != "adam" && opt != "adamw") r.fail_at("optimizer", "unknown optimizer '", opt, "' (expected adam or adamw)");
    c.adamw = opt == "adamw";
    c.weight_decay = nonneg_number(r, "weight_decay", def.weight_decay);
    c.schedule = parse_schedule(r.object("schedule"), def.schedule);
    if (c.schedule.type == ScheduleType::cosine && c.schedule.eta_min > c.lr)
        fail(r.file(), ": ", r.key_path("schedule.eta_min"), ": ", c.schedule.eta_min, " exceeds lr ", c.lr);
    c.clip_grad_norm = nonneg_number(r, "clip_grad_norm", def.clip_grad_norm);
    c.window_stride = positive_int(r, "window_stride", def.window_stride);
    c.checkpoint_every = r.integer("checkpoint_every", def.checkpoint_every);
    if (c.checkpoint_every < 0) r.fail_at("checkpoint_every", "must be >= 0 (0 = only at the end), got ", c.checkpoint_every);
    c.validate = r.boolean("validate", def.validate);
    {
        const std::string keep = r.text("keep", def.keep_best ? "best_validation" : "last");
        if (keep != "last" && keep != "best_validation")
            r.fail_at("keep", "unknown choice '", keep, "' (expected last or best_validation)");
        c.keep_best = keep == "best_validation";
        if (c.keep_best && !c.validate) r.fail_at("keep", "best_validation needs validate = true");
    }
    {
        JsonObjectReader a = r.object("augment");
        c.augment.yaw = a.boolean("yaw", def.augment.yaw);
        if (stage_without_offset(stage)) {
            if (a.has("offset_m"))
                a.fail_at("offset_m", "the ", stage_name(stage),
                          " stage has no offset augmentation: the global position normalization (Eq. 4-7) "
                          "removes a horizontal offset from X_t (and a pose has none); remove the key");
            c.augment.offset_m = 0.0;
        } else {
            c.augment.offset_m = nonneg_number(a, "offset_m", def.augment.offset_m);
            if (c.augment.offset_m > 1000) a.fail_at("offset_m", c.augment.offset_m, " m is not a plausible offset");
        }
        a.finish();
    }
    if (stage == Stage::sequence) {
        c.latent_yaw_copies = positive_int(r, "latent_yaw_copies", def.latent_yaw_copies);
        if (c.latent_yaw_copies > 360) r.fail_at("latent_yaw_copies", c.latent_yaw_copies, " is more than 360 copies");
        c.finetune_sparse = r.boolean("finetune_sparse", def.finetune_sparse);
    }
    r.finish();
    return c;
}

}  // namespace detail

// Parses config.train (messages name config.file). Absent stages take their defaults.
inline TrainConfig parse_train_config(const model::Config& config) {
    const std::string file = config.file.empty() ? std::string("config") : config.file;
    model::JsonObjectReader top(config.train, file, "train");
    TrainConfig t;
    t.prior = detail::parse_stage_config(top.object("prior"), prior_defaults(), Stage::prior);
    t.sparse = detail::parse_stage_config(top.object("sparse"), sparse_defaults(), Stage::sparse);
    t.sequence = detail::parse_stage_config(top.object("sequence"), sequence_defaults(), Stage::sequence);
    t.avatarposer = detail::parse_stage_config(top.object("avatarposer"), avatarposer_defaults(), Stage::avatarposer);
    if (top.has("vaehmd_pose"))
        t.vaehmd_pose = detail::parse_stage_config(top.object("vaehmd_pose"), vaehmd_defaults(), Stage::vaehmd_pose);
    if (top.has("vaehmd")) t.vaehmd = detail::parse_stage_config(top.object("vaehmd"), vaehmd_defaults(), Stage::vaehmd);
    t.file = file;
    top.finish();
    return t;
}

}  // namespace sparsepose::train
