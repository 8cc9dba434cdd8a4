#pragma once
// The training loop shared by the three stages (train_prior.hpp, train_sparse.hpp, train_sequence.hpp).
//
// A stage is a StageTask: the trained model, and its objective on a batch of training windows (with
// augmentation) or of validation windows (without). run_training_loop() does the rest:
//
//   for epoch e (from a checkpoint's epoch when resuming):
//     lr = StageConfig::lr_at(e) set on the optimizer
//     order = epoch_order(seed, stage, e, n)                       (train/seeds.hpp)
//     for batch b (from the checkpoint's batch when resuming): windows order[b B .. (b + 1) B)
//       zero_grad; objective (training mode); backward(total); clip_grad_norm (if > 0); Adam(W) step
//       log line (train/logger.hpp); progress (train/progress.hpp)
//       every checkpoint_every steps: a checkpoint (train/checkpoint.hpp)
//       --max-steps: stop here as if killed (no checkpoint, no model: for tests of --resume)
//     validation loss (eval mode, NoGradGuard, the same batch size, windows in order); log line
//     curves.svg rewritten
//     keep = best_validation: when the validation total is the lowest so far, the weights go to
//     RUN_DIR/best.safetensors and RUN_DIR/best.json ({"epoch", "step", "validation_total"})
//   final checkpoint (done) and RUN_DIR/model.safetensors (the last weights, or a copy of the best ones)
//
// Reproducibility: every random draw comes from the trained model's store generator (dropout, seeded by
// its init) or the run's augmentation generator, both saved in checkpoints, and the epoch order is a pure
// function of (seed, epoch). With the same thread count a resumed run repeats the uninterrupted run's
// arithmetic exactly, so its weights are bit-identical (tests/test_train.cpp checks it).
// The last batch of an epoch may be smaller than `batch` (no window is dropped).
#include <chrono>
#include <cmath>
#include <limits>
#include <filesystem>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "../core/parallel.hpp"
#include "../model/losses.hpp"
#include "../model/model_base.hpp"
#include "../optim/adam.hpp"
#include "../optim/clip_grad.hpp"
#include "checkpoint.hpp"
#include "logger.hpp"
#include "progress.hpp"
#include "run_dir.hpp"
#include "seeds.hpp"
#include "svg_plot.hpp"
#include "train_config.hpp"

namespace sparsepose::train {

inline constexpr const char* kBestModelFile = "best.safetensors";
inline constexpr const char* kBestFile = "best.json";

using Real = float;  // training runs in float

class StageTask {
public:
    virtual ~StageTask() = default;
    virtual Stage stage() const = 0;
    virtual model::ModelBase<Real>& model() = 0;
    virtual int64_t num_windows(bool validation) const = 0;
    // The objective of windows ids[first .. first + count) (train: augmented with draws from `augment`).
    virtual model::LossTerms<Real> train_loss(const std::vector<int64_t>& ids, size_t first, size_t count, Rng& augment) = 0;
    virtual model::LossTerms<Real> validation_loss(const std::vector<int64_t>& ids, size_t first, size_t count) = 0;
};

struct LoopOptions {
    std::string run_dir;
    const model::Config* config = nullptr;  // stored with the checkpoints and the final model
    StageConfig stage;
    bool resume = false;        // continue from RUN_DIR's checkpoint (if it has one)
    int64_t max_steps = 0;      // > 0: stop after this global step without a final checkpoint (simulated kill)
    bool progress = true;       // progress display on stderr
    std::map<std::string, std::string> model_metadata;  // extra __metadata__ of model.safetensors
    std::ostream* out = &std::cout;  // one-line messages (resume notes, the summary)
};

struct LoopResult {
    bool finished = false;       // all epochs done and model.safetensors written
    int64_t steps = 0;           // optimizer steps of the whole run
    int64_t steps_this_process = 0;
    double seconds = 0;          // training wall time of this process
    double windows_per_second = 0;
    nlohmann::json last_validation;  // the last validation record's "loss" (null when none)
    std::string model_path;
};

// Mean of every term over the validation windows (batch means weighted by window count).
inline std::map<std::string, double> validation_means(StageTask& task, int64_t batch) {
    const int64_t n = task.num_windows(true);
    std::vector<int64_t> ids(static_cast<size_t>(n));
    for (int64_t i = 0; i < n; ++i) ids[static_cast<size_t>(i)] = i;
    NoGradGuard no_grad;
    model::TrainingModeGuard<Real> eval(task.model().store(), false);
    std::map<std::string, double> sums;
    for (int64_t first = 0; first < n; first += batch) {
        const int64_t count = std::min(batch, n - first);
        const model::LossTerms<Real> terms =
            task.validation_loss(ids, static_cast<size_t>(first), static_cast<size_t>(count));
        for (const auto& [name, v] : terms.values()) sums[name] += v * static_cast<double>(count);
    }
    for (auto& [name, v] : sums) v /= static_cast<double>(n);
    return sums;
}

inline LoopResult run_training_loop(StageTask& task, const LoopOptions& o) {
    using Clock = std::chrono::steady_clock;
    if (!o.config) fail("run_training_loop: no config");
    const StageConfig& sc = o.stage;
    const std::string stage = stage_name(task.stage());
    model::ModelBase<Real>& m = task.model();
    nn::ParameterStore<Real>& store = m.store();
    const uint64_t seed = o.config->seed;
    std::ostream& out = *o.out;

    optim::AdamOptions ao = sc.adamw ? optim::adamw_options(sc.lr, sc.weight_decay) : optim::adam_options(sc.lr, sc.weight_decay);
    optim::Adam<Real> opt(store, ao);
    Rng augment(derive_seed(seed, "augment/" + stage));

    CheckpointState st;
    st.stage = stage;
    st.threads = num_threads();
    if (o.resume) {
        if (auto c = read_checkpoint_manifest(o.run_dir)) {
            if (c->stage != stage) fail(o.run_dir, "/", kCheckpointManifest, ": a '", c->stage, "' checkpoint, not '", stage, "'");
            load_checkpoint(o.run_dir, *c, m, opt);
            store.rng().set_state(c->store_rng);
            augment.set_state(c->augment_rng);
            if (c->threads != st.threads)
                out << "note: the run was checkpointed at " << c->threads << " thread(s) and resumes at " << st.threads
                    << "; the result will not be bit-identical to an uninterrupted run\n";
            const int threads = st.threads;
            st = *c;
            st.threads = threads;
            out << "resuming " << o.run_dir << " at epoch " << st.epoch + 1 << ", batch " << st.batch << " (step " << st.step
                << ")\n";
        } else {
            out << "note: " << o.run_dir << " has no checkpoint yet; starting from step 0\n";
        }
    }

    LoopResult res;
    res.model_path = o.run_dir + "/" + kModelFile;
    const auto model_meta = [&]() {
        std::map<std::string, std::string> meta = o.model_metadata;
        meta["stage"] = stage;
        meta["steps"] = std::to_string(st.step);
        meta["epochs"] = std::to_string(sc.epochs);
        return meta;
    };
    if (st.done) {
        if (!std::filesystem::exists(res.model_path)) model::save_model(res.model_path, m, *o.config, model_meta());
        out << o.run_dir << ": the run is already finished (" << st.step << " steps)\n";
        res.finished = true;
        res.steps = st.step;
        return res;
    }

    const std::string best_path = o.run_dir + "/" + kBestModelFile, best_json = o.run_dir + "/" + kBestFile;
    double best_total = std::numeric_limits<double>::infinity();
    if (sc.keep_best && o.resume && std::filesystem::exists(best_json))
        best_total = read_json_file(best_json).at("validation_total").get<double>();
    TrainLog log(o.run_dir + "/" + kLogFile, st.log_bytes);
    const int64_t n = task.num_windows(false);
    const int64_t B = sc.batch;
    const int64_t per_epoch = (n + B - 1) / B;
    const int64_t total_steps = per_epoch * sc.epochs;
    const bool validate = sc.validate && task.num_windows(true) > 0;
    if (sc.validate && !validate && st.step == 0)
        out << "note: the validation split has no windows; no validation loss is computed\n";
    TrainProgress progress(o.progress, stage, st.step, total_steps);
    const auto t0 = Clock::now();
    const double elapsed0 = st.elapsed_seconds;
    const int64_t step0 = st.step;
    auto elapsed = [&]() { return elapsed0 + std::chrono::duration<double>(Clock::now() - t0).count(); };
    auto checkpoint = [&](int64_t epoch, int64_t batch, bool done) {
        st.epoch = epoch;
        st.batch = batch;
        st.done = done;
        st.store_rng = store.rng().state();
        st.augment_rng = augment.state();
        st.log_bytes = log.bytes();
        st.elapsed_seconds = elapsed();
        write_checkpoint(o.run_dir, m, *o.config, opt, st);
    };
    auto write_curves = [&]() {
        write_curves_svg(read_log(log.path()), o.run_dir + "/" + kCurvesFile,
                         o.config->name + " - " + stage + " stage (" + o.run_dir + ")");
    };
    int64_t windows_done = 0;
    auto finish_counts = [&]() {
        res.steps = st.step;
        res.steps_this_process = st.step - step0;
        res.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
        res.windows_per_second = res.seconds > 0 ? static_cast<double>(windows_done) / res.seconds : 0;
    };

    const int64_t start_epoch = st.epoch, start_batch = st.batch;
    for (int64_t epoch = start_epoch; epoch < sc.epochs; ++epoch) {
        opt.set_lr(sc.lr_at(epoch));
        const std::vector<int64_t> order = epoch_order(seed, stage, epoch, n);
        const int64_t first_batch = epoch == start_epoch ? start_batch : 0;
        for (int64_t b = first_batch; b < per_epoch; ++b) {
            const int64_t first = b * B, count = std::min(B, n - first);
            store.zero_grad();
            model::LossTerms<Real> terms;
            {
                model::TrainingModeGuard<Real> train_mode(store, true);
                terms = task.train_loss(order, static_cast<size_t>(first), static_cast<size_t>(count), augment);
            }
            const double total = terms.total_value();
            if (!std::isfinite(total))
                fail(stage, " stage: the loss is ", total, " at epoch ", epoch + 1, ", step ", st.step + 1,
                     " (diverged? lower train.", stage, ".lr or enable clip_grad_norm)");
            backward(terms.total);
            double grad_norm = -1;
            if (sc.clip_grad_norm > 0) grad_norm = optim::clip_grad_norm(store, sc.clip_grad_norm);
            opt.step();
            ++st.step;
            windows_done += count;
            nlohmann::json rec = {{"kind", "train"}, {"epoch", epoch}, {"step", st.step}, {"batch", b},
                                  {"windows", count}, {"lr", opt.lr()}};
            nlohmann::json loss = nlohmann::json::object();
            std::vector<std::pair<std::string, double>> shown;
            for (const auto& [name, v] : terms.values()) loss[name] = v;
            shown.emplace_back("loss", total);
            for (const auto& [name, v] : terms.terms) shown.emplace_back(name, static_cast<double>(v.value()[0]));
            rec["loss"] = loss;
            if (grad_norm >= 0) rec["grad_norm"] = grad_norm;
            rec["seconds"] = elapsed();
            log.write(rec);
            progress.update(epoch, sc.epochs, st.step, shown, b + 1 == per_epoch);
            const bool last = epoch + 1 == sc.epochs && b + 1 == per_epoch;
            if (sc.checkpoint_every > 0 && st.step % sc.checkpoint_every == 0 && !last) checkpoint(epoch, b + 1, false);
            if (o.max_steps > 0 && st.step >= o.max_steps && !last) {
                progress.message("[" + stage + "] stopped after step " + std::to_string(st.step) +
                                 " (--max-steps); continue with --resume");
                finish_counts();
                return res;
            }
        }
        if (validate) {
            const std::map<std::string, double> v = validation_means(task, B);
            nlohmann::json loss = nlohmann::json::object();
            std::string text = "[" + stage + "] epoch " + std::to_string(epoch + 1) + "/" + std::to_string(sc.epochs) +
                               " validation:";
            char buf[64];
            for (const auto& [name, x] : v) {
                loss[name] = x;
                std::snprintf(buf, sizeof buf, " %s %.5g", name.c_str(), x);
                text += buf;
            }
            log.write({{"kind", "validation"}, {"epoch", epoch}, {"step", st.step}, {"windows", task.num_windows(true)},
                       {"loss", loss}, {"seconds", elapsed()}});
            res.last_validation = loss;
            if (sc.keep_best && v.count("total") && v.at("total") < best_total) {
                best_total = v.at("total");
                model::save_model(best_path, m, *o.config, model_meta());
                write_text_atomic(best_json, nlohmann::json{{"epoch", epoch + 1}, {"step", st.step},
                                                            {"validation_total", best_total}}.dump() + "\n");
                text += " (best so far: kept)";
            }
            progress.message(text);
        }
        write_curves();
    }
    progress.finish();
    checkpoint(sc.epochs, 0, true);
    if (sc.keep_best && std::filesystem::exists(best_path)) {
        std::filesystem::copy_file(best_path, res.model_path, std::filesystem::copy_options::overwrite_existing);
        const nlohmann::json b = read_json_file(best_json);
        out << o.run_dir << ": kept the weights of epoch " << b.at("epoch").get<int64_t>() << " (lowest validation total "
            << b.at("validation_total").get<double>() << ", " << kBestFile << ")\n";
    } else {
        model::save_model(res.model_path, m, *o.config, model_meta());
    }
    res.finished = true;
    finish_counts();
    return res;
}

}  // namespace sparsepose::train
