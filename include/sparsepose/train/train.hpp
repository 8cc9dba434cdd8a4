#pragma once
// One training run of one stage, as `sparsepose train STAGE` does it (tools/cmd_train.hpp):
//
//   TrainOptions o; o.stage = Stage::sparse; o.config_path = "configs/small.json"; o.data_dir = "prepared";
//   o.out_dir = "runs/sparse"; o.prior_dir = "runs/prior";
//   TrainResult r = train::run(o);
//
// Order of work (every check before anything is written, so a bad invocation leaves no run directory):
//   1. the config (model/config.hpp + train_config.hpp; --seed overrides its seed), the thread count
//   2. the runs this stage depends on (run_dir.hpp open_run: finished, right stage, matching sizes)
//   3. the dataset (stage_data.hpp: matches the config), the optional CLIP targets
//   4. RUN_DIR (run_dir.hpp prepare_run_dir: refused unless --resume / --force)
//   5. the stage task (sequence stage: the latent cache) and the loop (trainer.hpp)
// Stages and what they need: prior: nothing; sparse: --prior; seq: --prior when loss.motion > 0,
// --sparse when model.sequence.motion_embedding is true (a run given but not needed is ignored, noted);
// avatarposer (the Table 1 baseline, train_avatarposer.hpp): nothing, but the config's model.avatarposer.
// the VAE-HMD baseline (train_vaehmd.hpp): vaehmd_pose: nothing; vaehmd: --prior = a vaehmd_pose run.
// train.sequence.finetune_sparse: the sequence stage trains the sparse encoder too (train_finetune.hpp).
// Data parallel (TrainOptions::comm, docs/distributed.md): every process runs this; they first compare a
// hash of the config, the inputs and the options (an error names the rank that differs); rank 0 alone
// locks and prepares RUN_DIR and builds the task first (the latent cache), the others then read it.
#include <iostream>
#include <memory>
#include <optional>
#include <string>

#include "../core/parallel.hpp"
#include "../model/clip_targets.hpp"
#include "../model/config.hpp"
#include "../version.hpp"
#include "communicator.hpp"
#include "run_dir.hpp"
#include "stage_data.hpp"
#include "train_avatarposer.hpp"
#include "train_config.hpp"
#include "train_prior.hpp"
#include "train_finetune.hpp"
#include "train_sequence.hpp"
#include "train_sparse.hpp"
#include "train_vaehmd.hpp"
#include "trainer.hpp"

namespace sparsepose::train {

struct TrainOptions {
    Stage stage = Stage::prior;
    std::string config_path, data_dir, out_dir;
    std::string prior_dir, sparse_dir;  // finished runs of the earlier stages ("" = not given)
    std::string clip_path;              // CLIP targets (prior and sparse stages; "" = none)
    bool resume = false, force = false;
    int threads = 0;                    // > 0: set the thread count once for the run
    int64_t max_steps = 0;              // > 0: stop after this global step as if killed
    std::optional<uint64_t> seed;       // overrides the config's seed
    bool progress = true;
    std::ostream* out = &std::cout;
    // Data-parallel training (trainer.hpp, docs/distributed.md): the processes of the run (null: this one
    // alone). Rank 0 prepares RUN_DIR and writes every file; the others only read it (a shared file system).
    Communicator* comm = nullptr;
    int64_t checksum_every = 50;        // steps between the cross-process parameter checks
    double collective_timeout = 600;    // seconds one wait in a collective of the loop may last (0: no bound)
    FaultInjection fault;               // tests only
};

struct TrainResult {
    LoopResult loop;
    std::string run_dir;
    int threads = 1;
};

inline TrainResult run(const TrainOptions& o) {
    Communicator& comm = o.comm ? *o.comm : serial_communicator();
    const bool lead = comm.rank() == 0;
    std::ostream null_out(nullptr);
    std::ostream& out = lead ? *o.out : null_out;
    if (o.config_path.empty()) fail("train: no config (--config)");
    if (o.data_dir.empty()) fail("train: no dataset (--data)");
    if (o.out_dir.empty()) fail("train: no run directory (--out)");
    model::Config config = model::read_config(o.config_path);
    if (o.seed) config.seed = *o.seed;
    const TrainConfig tc = parse_train_config(config);
    const StageConfig& sc = tc.stage(o.stage);
    if (o.stage == Stage::avatarposer) model::AvatarPoser<Real>::require_config(config);  // its sizes, before anything
    const bool vaehmd = o.stage == Stage::vaehmd_pose || o.stage == Stage::vaehmd;
    if (vaehmd) model::vaehmd_config(config);  // model.vaehmd must be there
    if (o.threads > 0) set_num_threads(o.threads);
    const int threads = num_threads();
    auto note = [&out](const std::string& s) { out << s << "\n" << std::flush; };

    // 2. dependencies
    std::optional<RunModel> prior_run, sparse_run;
    bool need_prior = false, need_sparse = false;
    if (o.stage == Stage::sparse || o.stage == Stage::vaehmd) need_prior = true;
    if (o.stage == Stage::sequence) {
        need_prior = config.loss.motion > 0;
        need_sparse = config.model.sequence.motion_embedding;
    }
    if (need_prior && o.prior_dir.empty()) {
        if (o.stage == Stage::vaehmd)
            fail("train vaehmd: needs the finished pose VAE run (--prior RUN_DIR of `sparsepose train vaehmd-pose`), "
                 "whose decoder it loads and freezes");
        fail("train ", stage_name(o.stage), ": needs the motion prior run (--prior RUN_DIR)",
             o.stage == Stage::sequence ? " for the motion loss (loss.motion > 0)" : "");
    }
    if (need_sparse && o.sparse_dir.empty())
        fail("train seq: needs the sparse encoder run (--sparse RUN_DIR) for the motion embeddings "
             "(model.sequence.motion_embedding is true; set it false for the No Motion Prior ablation)");
    if (!o.prior_dir.empty()) {
        if (o.stage == Stage::vaehmd) {
            prior_run = open_run(o.prior_dir, Stage::vaehmd_pose, "--prior");
            check_vaehmd_pose_run(*prior_run, "--prior", config);
        } else if (need_prior) {
            prior_run = open_run(o.prior_dir, Stage::prior, "--prior");
            check_prior_run(*prior_run, "--prior", config);
        } else {
            note("note: --prior is not used by this run; ignored");
        }
    }
    if (!o.sparse_dir.empty()) {
        if (need_sparse) {
            sparse_run = open_run(o.sparse_dir, Stage::sparse, "--sparse");
            check_sparse_run(*sparse_run, "--sparse", config);
        } else {
            note("note: --sparse is not used by this run; ignored");
        }
    }
    if (!o.clip_path.empty() && (o.stage == Stage::sequence || o.stage == Stage::avatarposer || vaehmd))
        fail("train ", o.stage == Stage::sequence ? "seq" : stage_name(o.stage),
             ": --clip is for the prior and sparse stages (this stage's losses have no CLIP terms)");
    if (!o.clip_path.empty() && comm.size() > 1)
        fail("train ", stage_name(o.stage), ": --clip is not supported with ", comm.size(),
             " processes yet (the CLIP terms are computed only for the windows that have targets, so the processes' "
             "shares of a batch would compute different terms); train with CLIP targets in one process");

    // 3. data
    const int64_t window = o.stage == Stage::avatarposer ? config.model.avatarposer->window
                           : vaehmd                      ? vaehmd_stage_window(o.stage, config)
                                                         : config.window;
    const StageData data(o.data_dir, config, sc.window_stride, window);
    std::unique_ptr<model::ClipTargets> clip;
    if (!o.clip_path.empty()) {
        clip = std::make_unique<model::ClipTargets>(model::ClipTargets::read(o.clip_path));
        clip->check_dim(config.model.prior.d_model);
        std::map<std::string, int64_t> frames;  // every sequence of the dataset's train and validation splits
        std::vector<model::ClipWindow> trainable;
        for (const bool v : {false, true})
            for (const auto& seq : data.sequences(v)) frames[seq.record.name] = seq.frames();
        for (const auto& w : data.windows(false))
            trainable.push_back({data.sequences(false)[static_cast<size_t>(w.sequence)].record.name, w.end});
        clip->check_matches(frames, trainable, o.data_dir);
    }

    // 4. the run directory
    nlohmann::json identity = {{"dataset_crc32", data.fingerprint()}};
    if (prior_run) identity["prior_model_crc32"] = prior_run->crc32;
    if (sparse_run) identity["sparse_model_crc32"] = sparse_run->crc32;
    if (clip) identity["clip_crc32"] = file_crc32(o.clip_path);
    const nlohmann::json run_json = {{"format", "sparsepose-run"},
                                     {"version", 1},
                                     {"stage", stage_name(o.stage)},
                                     {"identity", identity},
                                     {"seed", config.seed},
                                     {"threads", threads},
                                     {"created_by", std::string("sparsepose ") + version_string()},
                                     {"inputs",
                                      {{"config", o.config_path},
                                       {"data", o.data_dir},
                                       {"prior", o.prior_dir},
                                       {"sparse", o.sparse_dir},
                                       {"clip", o.clip_path}}}};
    const nlohmann::json config_json = model::to_json(config);
    if (comm.size() > 1) {
        // Every process must train the same thing: config, stage, inputs (their CRCs), dataset, options.
        const std::string id = nlohmann::json{{"stage", stage_name(o.stage)}, {"config", config_json},
                                              {"identity", identity}, {"resume", o.resume}, {"force", o.force},
                                              {"max_steps", o.max_steps}, {"checksum_every", o.checksum_every},
                                              {"train_windows", data.num_windows(false)},
                                              {"validation_windows", data.num_windows(true)}}.dump();
        check_same_on_all_ranks(comm, fnv1a64(id.data(), id.size()),
                                "the config, the dataset, the earlier stages' models or the train options (" +
                                    o.config_path + ", " + o.data_dir + ")");
    }
    if (comm.size() > sc.batch)
        fail("train ", stage_name(o.stage), ": train.", stage_name(o.stage), ".batch ", sc.batch, " in ", o.config_path,
             " is the global batch and is smaller than the ", comm.size(),
             " processes; use at most that many processes (or a larger batch)");
    std::optional<RunDirLock> lock;  // held until train() returns: one run per RUN_DIR
    bool resuming = false;
    if (lead) {
        lock.emplace(o.out_dir);
        if (!lock->stale_owner().empty()) note("note: took over the lock of a dead run (pid " + lock->stale_owner() + ")");
        resuming = prepare_run_dir(o.out_dir, o.resume, o.force, run_json, config_json);
    }
    if (comm.size() > 1) {
        resuming = comm.all_gather(resuming ? 1 : 0)[0] != 0;  // rank 0's decision
        if (!lead) {
            std::error_code ec;
            std::filesystem::create_directories(o.out_dir, ec);  // a node without the shared RUN_DIR
        }
    }

    // 5. the task and the loop
    out << "train " << stage_name(o.stage) << ": " << data.num_windows(false) << " train windows, "
        << data.num_windows(true) << " validation windows of " << data.window() << " frame(s) (stride " << sc.window_stride
        << "), batch " << sc.batch << ", " << sc.epochs << " epoch(s), " << threads << " thread(s)\n"
        << std::flush;
    std::unique_ptr<StageTask> task;
    // Rank 0 builds the task first (the sequence stage writes its latent cache), then the others (which
    // read the cache rank 0 wrote).
    if (!lead) comm.all_gather(0);
    if (o.stage == Stage::prior) task = std::make_unique<PriorTask>(config, sc, data, clip.get());
    else if (o.stage == Stage::sparse) task = std::make_unique<SparseTask>(config, sc, data, *prior_run, clip.get());
    else if (o.stage == Stage::avatarposer) task = std::make_unique<AvatarPoserTask>(config, sc, data);
    else if (o.stage == Stage::vaehmd_pose) task = std::make_unique<VaeHmdPoseTask>(config, sc, data);
    else if (o.stage == Stage::vaehmd) task = std::make_unique<VaeHmdTask>(config, sc, data, *prior_run);
    else if (sc.finetune_sparse)
        task = std::make_unique<FinetuneTask>(config, sc, data, prior_run ? &*prior_run : nullptr, *sparse_run);
    else
        task = std::make_unique<SequenceTask>(config, sc, data, prior_run ? &*prior_run : nullptr,
                                              sparse_run ? &*sparse_run : nullptr,
                                              o.out_dir + "/" + kLatentCacheFile, note);
    out << "model " << task->model().kind() << ": " << task->model().num_parameters() << " parameters\n" << std::flush;
    if (lead && comm.size() > 1) comm.all_gather(0);
    if (comm.size() > 1)
        out << "data parallel: " << comm.size() << " processes (" << comm.name() << "), global batch " << sc.batch
            << " (" << sc.batch / comm.size() << (sc.batch % comm.size() ? "-" + std::to_string(sc.batch / comm.size() + 1) : "")
            << " windows per process)\n"
            << std::flush;

    LoopOptions lo;
    lo.run_dir = o.out_dir;
    lo.config = &config;
    lo.stage = sc;
    lo.resume = resuming;
    lo.max_steps = o.max_steps;
    lo.progress = o.progress;
    lo.out = &out;
    lo.comm = &comm;
    lo.checksum_every = o.checksum_every;
    lo.collective_timeout = o.collective_timeout;
    lo.fault = o.fault;
    lo.model_metadata["dataset_crc32"] = std::to_string(data.fingerprint());
    if (prior_run) lo.model_metadata["prior_model_crc32"] = std::to_string(prior_run->crc32);
    if (sparse_run) lo.model_metadata["sparse_model_crc32"] = std::to_string(sparse_run->crc32);
    TrainResult r;
    r.run_dir = o.out_dir;
    r.threads = threads;
    r.loop = run_training_loop(*task, lo);
    if (lead && r.loop.finished && sc.finetune_sparse && o.stage == Stage::sequence) {
        // The combined model -> a plain sequence model and the finetuned sparse encoder (train_finetune.hpp).
        std::map<std::string, std::string> meta = lo.model_metadata;
        meta["stage"] = stage_name(o.stage);
        meta["steps"] = std::to_string(r.loop.steps);
        meta["epochs"] = std::to_string(sc.epochs);
        meta["sparse_start_crc32"] = meta["sparse_model_crc32"];
        if (sc.keep_best && std::filesystem::exists(o.out_dir + "/" + kBestModelFile))
            model::load_model(o.out_dir + "/" + kBestModelFile, task->model());  // the kept weights, then split
        static_cast<const FinetuneTask&>(*task).write_split_models(o.out_dir, meta);
        out << "finetuned sparse encoder -> " << o.out_dir << "/" << kFinetunedSparseDir << "/" << kModelFile << "\n";
    }
    return r;
}

}  // namespace sparsepose::train
