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
// Reproducibility: every random draw of a step is keyed by (seed, step, the window's position in the
// global batch), so it does not depend on how the batch is split over processes:
//   augmentation  WindowDraws: window i's own Rng(derive_seed(derive_seed(seed, "augment/STAGE", step),
//                 "window", position)), handed to StageTask::train_loss
//   dropout, VAE noise   the store generator in batch-keyed mode (core/rng.hpp Rng::set_batch_key with
//                 key derive_seed(seed, "dropout/STAGE", step)): every drawn tensor is batch-major and
//                 its row r draws from a generator of (key, draw call, position)
//   window order  epoch_order(seed, stage, epoch, n), a pure function (train/seeds.hpp)
// With the same thread count (and process count) a resumed run repeats the uninterrupted run's arithmetic
// exactly, so its weights are bit-identical (tests/test_train.cpp checks it).
// The last batch of an epoch may be smaller than `batch` (no window is dropped).
//
// Data parallel (docs/distributed.md): with a Communicator of N > 1 processes (MPI, `mpirun -np N`),
// every process runs this loop on every global batch; process r computes the windows [count r / N,
// count (r + 1) / N) of it (an uneven split when N does not divide the batch), the losses divide by the
// global count (core/data_parallel.hpp: a CountReducer is installed for the forward pass), the flat
// gradient buffer is summed over the processes (one Communicator::sum per step) and every process takes
// the same optimizer step. A batch smaller than N (the last of an epoch) is computed whole on every
// process (no reduction). Rank 0 alone writes the log, curves, checkpoints and models. Every
// checksum_every steps (and at every checkpoint and the end) the processes compare a checksum of their
// parameters: a diverged process is an error naming its rank and the step.
//
// What a StageTask must do to be correct under data parallelism (and so to equal one process):
//   - draw augmentation for window i of train_loss(ids, first, count, draws) only from draws[i];
//   - draw any other randomness of the forward pass from the store generator through Rng::draw_each on
//     a batch-major tensor (nn::Dropout, attention and LSTM dropout, the VAE noise already do);
//   - compute every loss term as a weighted mean of detail::weighted_mean (model/losses.hpp), or of
//     anything whose normalizer goes through global_count(), and the same terms on every shard.
#include <chrono>
#include <csignal>
#include <cmath>
#include <limits>
#include <filesystem>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

#include "../core/parallel.hpp"
#include "../model/losses.hpp"
#include "../model/model_base.hpp"
#include "../optim/adam.hpp"
#include "../optim/clip_grad.hpp"
#include "../core/data_parallel.hpp"
#include "checkpoint.hpp"
#include "communicator.hpp"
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

// The augmentation generators of one call of StageTask::train_loss: draws[i] for window i of the call
// (ids[first + i]), keyed by the step and the window's position in the global batch.
class WindowDraws {
public:
    WindowDraws(uint64_t step_key, int64_t first_position, int64_t count) {
        rngs_.reserve(static_cast<size_t>(count));
        for (int64_t i = 0; i < count; ++i)
            rngs_.emplace_back(derive_seed(step_key, "window", static_cast<uint64_t>(first_position + i)));
    }
    Rng& operator[](size_t i) {
        if (i >= rngs_.size()) fail("WindowDraws: window ", i, " of a call with ", rngs_.size());
        return rngs_[i];
    }
    size_t size() const { return rngs_.size(); }

private:
    std::vector<Rng> rngs_;
};

class StageTask {
public:
    virtual ~StageTask() = default;
    virtual Stage stage() const = 0;
    virtual model::ModelBase<Real>& model() = 0;
    virtual int64_t num_windows(bool validation) const = 0;
    // The objective of windows ids[first .. first + count) (train: window i augmented with draws from
    // draws[i] only; see the top of this file for what else data parallelism asks of a task).
    virtual model::LossTerms<Real> train_loss(const std::vector<int64_t>& ids, size_t first, size_t count,
                                              WindowDraws& draws) = 0;
    virtual model::LossTerms<Real> validation_loss(const std::vector<int64_t>& ids, size_t first, size_t count) = 0;
};

// Fault injection for the tests of the data-parallel checks (tools: SPARSEPOSE_TEST_FAULT, cmd_train.hpp).
struct FaultInjection {
    int rank = -1;         // the process it happens on (-1: none)
    int64_t step = 0;      // after this optimizer step
    bool kill = false;     // raise SIGKILL (a process that dies)
    bool perturb = false;  // change one parameter of that process (a process that diverges)
    bool stall = false;    // sleep for an hour (a process that is alive but stuck)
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
    Communicator* comm = nullptr;    // data-parallel processes (null: this process alone)
    int64_t checksum_every = 50;     // steps between the cross-process parameter checks (> 0)
    double collective_timeout = 600;  // seconds a process may wait in one collective of the loop (0: no bound)
    FaultInjection fault;
};

struct LoopResult {
    bool finished = false;       // all epochs done and model.safetensors written
    int64_t steps = 0;           // optimizer steps of the whole run
    int64_t steps_this_process = 0;
    double seconds = 0;          // training wall time of this process
    double windows_per_second = 0;  // global: windows of all processes per second
    double reduce_seconds = 0;   // of `seconds`: in the gradient sum over processes
    int ranks = 1;
    nlohmann::json last_validation;  // the last validation record's "loss" (null when none)
    std::string model_path;
};

namespace detail {

// The CountReducer of a sharded forward pass (core/data_parallel.hpp) and the check that every process
// computed the same loss terms: each call sums (value, tag, tag^2) over the processes, tag = the call's
// number in this pass (or -1 at the end of the pass, finish()); the tags agree iff N sum(tag^2) ==
// sum(tag)^2 and sum(tag) == N tag.
class ShardReducer final : public CountReducer {
public:
    ShardReducer(Communicator& comm, std::string where) : comm_(comm), where_(std::move(where)) {}
    double sum_count(double local) override { return exchange(local, static_cast<double>(calls_++)); }
    // The end of the forward pass: every process must have made as many calls.
    void finish() { exchange(0.0, -1.0); }

private:
    double exchange(double value, double tag) {
        double x[3] = {value, tag, tag * tag};
        comm_.sum(x, 3);
        const double n = comm_.size();
        if (x[1] != n * tag || n * x[2] != x[1] * x[1])
            fail(where_, ": the processes computed different loss terms (rank ", comm_.rank(), " is at ",
                 tag < 0 ? std::string("the end of its forward pass") : "loss normalizer #" + std::to_string(calls_),
                 "); every process must compute the same terms on its share of the batch (trainer.hpp)");
        return x[0];
    }
    Communicator& comm_;
    std::string where_;
    int64_t calls_ = 0;
};

// The windows [lo, hi) of a global batch of `count` that process `rank` of `size` computes; the whole
// batch on every process when it has fewer windows than processes.
inline std::pair<int64_t, int64_t> shard_of(int64_t count, int rank, int size) {
    if (size <= 1 || count < size) return {0, count};
    return {count * rank / size, count * (rank + 1) / size};
}

// Term values of a pass (name -> value, "total" included), summed over the processes when sharded.
inline std::vector<std::pair<std::string, double>> reduced_values(const model::LossTerms<Real>& terms, Communicator& comm,
                                                                  bool sharded) {
    std::vector<std::pair<std::string, double>> v;
    v.emplace_back("total", terms.total_value());
    for (const auto& [name, t] : terms.terms) v.emplace_back(name, static_cast<double>(t.value()[0]));
    if (sharded) {
        std::vector<double> x;
        for (const auto& p : v) x.push_back(p.second);
        comm.sum(x.data(), static_cast<int64_t>(x.size()));
        for (size_t i = 0; i < x.size(); ++i) v[i].second = x[i];
    }
    return v;
}

}  // namespace detail

// Mean of every term over the validation windows (batch means weighted by window count; each batch
// shared by the processes as in training).
inline std::map<std::string, double> validation_means(StageTask& task, int64_t batch, Communicator& comm) {
    const int64_t n = task.num_windows(true);
    std::vector<int64_t> ids(static_cast<size_t>(n));
    for (int64_t i = 0; i < n; ++i) ids[static_cast<size_t>(i)] = i;
    NoGradGuard no_grad;
    model::TrainingModeGuard<Real> eval(task.model().store(), false);
    std::map<std::string, double> sums;
    for (int64_t first = 0; first < n; first += batch) {
        const int64_t count = std::min(batch, n - first);
        const auto [lo, hi] = detail::shard_of(count, comm.rank(), comm.size());
        const bool sharded = hi - lo < count;
        detail::ShardReducer reducer(comm, "validation");
        model::LossTerms<Real> terms;
        {
            CountReducerGuard g(sharded ? &reducer : nullptr);
            terms = task.validation_loss(ids, static_cast<size_t>(first + lo), static_cast<size_t>(hi - lo));
        }
        if (sharded) reducer.finish();
        for (const auto& [name, v] : detail::reduced_values(terms, comm, sharded))
            sums[name] += v * static_cast<double>(count);
    }
    for (auto& [name, v] : sums) v /= static_cast<double>(n);
    return sums;
}

// Checksum of the parameter values (FNV-1a 64 of their bytes).
inline uint64_t parameter_checksum(nn::ParameterStore<Real>& store) {
    const Tensor<Real>& v = store.values();
    return fnv1a64(v.data(), static_cast<size_t>(v.numel()) * sizeof(Real));
}

inline LoopResult run_training_loop(StageTask& task, const LoopOptions& o) {
    using Clock = std::chrono::steady_clock;
    if (!o.config) fail("run_training_loop: no config");
    if (o.checksum_every < 1) fail("run_training_loop: checksum_every must be >= 1, got ", o.checksum_every);
    Communicator& comm = o.comm ? *o.comm : serial_communicator();
    const int rank = comm.rank(), ranks = comm.size();
    const bool lead = rank == 0;  // writes the log, curves, checkpoints and models
    const StageConfig& sc = o.stage;
    const std::string stage = stage_name(task.stage());
    model::ModelBase<Real>& m = task.model();
    nn::ParameterStore<Real>& store = m.store();
    const uint64_t seed = o.config->seed;
    std::ostream null_out(nullptr);
    std::ostream& out = lead ? *o.out : null_out;

    optim::AdamOptions ao = sc.adamw ? optim::adamw_options(sc.lr, sc.weight_decay) : optim::adam_options(sc.lr, sc.weight_decay);
    optim::Adam<Real> opt(store, ao);
    Rng augment(derive_seed(seed, "augment/" + stage));  // only its state is saved (the manifest's format)

    CheckpointState st;
    st.stage = stage;
    st.threads = num_threads();
    st.ranks = ranks;
    if (o.resume) {
        if (auto c = read_checkpoint_manifest(o.run_dir)) {
            if (c->stage != stage) fail(o.run_dir, "/", kCheckpointManifest, ": a '", c->stage, "' checkpoint, not '", stage, "'");
            load_checkpoint(o.run_dir, *c, m, opt);
            store.rng().set_state(c->store_rng);
            augment.set_state(c->augment_rng);
            if (c->threads != st.threads)
                out << "note: the run was checkpointed at " << c->threads << " thread(s) and resumes at " << st.threads
                    << "; the result will not be bit-identical to an uninterrupted run\n";
            if (c->ranks != ranks)
                out << "note: the run was checkpointed with " << c->ranks << " process(es) and resumes with " << ranks
                    << "; the result will equal an uninterrupted run up to rounding only\n";
            const int threads = st.threads;
            st = *c;
            st.threads = threads;
            st.ranks = ranks;
            out << "resuming " << o.run_dir << " at epoch " << st.epoch + 1 << ", batch " << st.batch << " (step " << st.step
                << ")\n";
        } else {
            out << "note: " << o.run_dir << " has no checkpoint yet; starting from step 0\n";
        }
    }

    LoopResult res;
    res.ranks = ranks;
    res.model_path = o.run_dir + "/" + kModelFile;
    const auto model_meta = [&]() {
        std::map<std::string, std::string> meta = o.model_metadata;
        meta["stage"] = stage;
        meta["steps"] = std::to_string(st.step);
        meta["epochs"] = std::to_string(sc.epochs);
        return meta;
    };
    // Every process must start from the same weights and optimizer state (the same init or checkpoint).
    auto check_parameters = [&](const char* when) {
        if (ranks == 1) return;
        const std::vector<uint64_t> all = comm.all_gather(parameter_checksum(store));
        for (size_t r = 1; r < all.size(); ++r)
            if (all[r] != all[0])
                fail(stage, " stage: the parameters of rank ", r, " differ from rank 0's ", when, " step ", st.step,
                     " (checksum ", std::hex, all[r], " vs ", all[0], std::dec,
                     "): the processes diverged; resume from the last checkpoint (--resume)");
    };
    // The loop's collectives are bounded (train/collective_watchdog.hpp); the set-up's are not: there rank 0
    // may legitimately compute for long (the sequence stage's latent cache) while the others wait.
    comm.set_collective_timeout(o.collective_timeout);
    struct LiftBound {
        Communicator& c;
        ~LiftBound() { c.set_collective_timeout(0); }
    } lift_bound{comm};
    comm.at_step(st.step);
    check_parameters("at");
    if (st.done) {
        if (lead && !std::filesystem::exists(res.model_path)) model::save_model(res.model_path, m, *o.config, model_meta());
        out << o.run_dir << ": the run is already finished (" << st.step << " steps)\n";
        res.finished = true;
        res.steps = st.step;
        return res;
    }

    const std::string best_path = o.run_dir + "/" + kBestModelFile, best_json = o.run_dir + "/" + kBestFile;
    double best_total = std::numeric_limits<double>::infinity();
    if (sc.keep_best && o.resume && std::filesystem::exists(best_json))
        best_total = read_json_file(best_json).at("validation_total").get<double>();
    std::unique_ptr<TrainLog> log;
    if (lead) log = std::make_unique<TrainLog>(o.run_dir + "/" + kLogFile, st.log_bytes);
    const int64_t n = task.num_windows(false);
    const int64_t B = sc.batch;
    const int64_t per_epoch = (n + B - 1) / B;
    const int64_t total_steps = per_epoch * sc.epochs;
    const bool validate = sc.validate && task.num_windows(true) > 0;
    if (sc.validate && !validate && st.step == 0)
        out << "note: the validation split has no windows; no validation loss is computed\n";
    TrainProgress progress(o.progress && lead, stage, st.step, total_steps);
    const auto t0 = Clock::now();
    const double elapsed0 = st.elapsed_seconds;
    const int64_t step0 = st.step;
    auto elapsed = [&]() { return elapsed0 + std::chrono::duration<double>(Clock::now() - t0).count(); };
    auto checkpoint = [&](int64_t epoch, int64_t batch, bool done) {
        check_parameters("after");
        st.epoch = epoch;
        st.batch = batch;
        st.done = done;
        st.store_rng = store.rng().state();
        st.augment_rng = augment.state();
        st.elapsed_seconds = elapsed();
        if (!lead) return;
        st.log_bytes = log->bytes();
        write_checkpoint(o.run_dir, m, *o.config, opt, st);
    };
    auto write_curves = [&]() {
        if (!lead) return;
        write_curves_svg(read_log(log->path()), o.run_dir + "/" + kCurvesFile,
                         o.config->name + " - " + stage + " stage (" + o.run_dir + ")");
    };
    int64_t windows_done = 0;
    double reduce_seconds = 0;
    auto finish_counts = [&]() {
        res.steps = st.step;
        res.steps_this_process = st.step - step0;
        res.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
        res.windows_per_second = res.seconds > 0 ? static_cast<double>(windows_done) / res.seconds : 0;
        res.reduce_seconds = reduce_seconds;
    };
    Tensor<Real>& grads = store.grads();

    const int64_t start_epoch = st.epoch, start_batch = st.batch;
    for (int64_t epoch = start_epoch; epoch < sc.epochs; ++epoch) {
        opt.set_lr(sc.lr_at(epoch));
        const std::vector<int64_t> order = epoch_order(seed, stage, epoch, n);
        const int64_t first_batch = epoch == start_epoch ? start_batch : 0;
        for (int64_t b = first_batch; b < per_epoch; ++b) {
            const int64_t first = b * B, count = std::min(B, n - first);
            const auto [lo, hi] = detail::shard_of(count, rank, ranks);
            const bool sharded = hi - lo < count;
            store.zero_grad();
            model::LossTerms<Real> terms;
            {
                const std::string where = stage + " stage, step " + std::to_string(st.step + 1);
                detail::ShardReducer reducer(comm, where);
                {
                    model::TrainingModeGuard<Real> train_mode(store, true);
                    CountReducerGuard counts(sharded ? &reducer : nullptr);
                    store.rng().set_batch_key({derive_seed(seed, "dropout/" + stage, static_cast<uint64_t>(st.step)), lo, hi - lo});
                    WindowDraws draws(derive_seed(seed, "augment/" + stage, static_cast<uint64_t>(st.step)), lo, hi - lo);
                    try {
                        terms = task.train_loss(order, static_cast<size_t>(first + lo), static_cast<size_t>(hi - lo), draws);
                    } catch (...) {
                        store.rng().clear_batch_key();
                        throw;
                    }
                    store.rng().clear_batch_key();
                }
                if (sharded) reducer.finish();
            }
            const std::vector<std::pair<std::string, double>> values = detail::reduced_values(terms, comm, sharded);
            const double total = values[0].second;
            if (!std::isfinite(total))
                fail(stage, " stage: the loss is ", total, " at epoch ", epoch + 1, ", step ", st.step + 1,
                     " (diverged? lower train.", stage, ".lr or enable clip_grad_norm)");
            backward(terms.total);
            if (sharded) {
                const auto r0 = Clock::now();
                comm.sum(grads.data(), grads.numel());  // the gradient of the global batch's loss
                reduce_seconds += std::chrono::duration<double>(Clock::now() - r0).count();
            }
            double grad_norm = -1;
            if (sc.clip_grad_norm > 0) grad_norm = optim::clip_grad_norm(store, sc.clip_grad_norm);
            opt.step();
            ++st.step;
            comm.at_step(st.step);
            windows_done += count;
            if (o.fault.rank == rank && o.fault.step == st.step) {
                if (o.fault.kill) std::raise(SIGKILL);
                if (o.fault.perturb) store.values().data()[0] += Real(1e-3);
                if (o.fault.stall) std::this_thread::sleep_for(std::chrono::hours(1));
            }
            const bool last = epoch + 1 == sc.epochs && b + 1 == per_epoch;
            const bool stop = o.max_steps > 0 && st.step >= o.max_steps && !last;
            const bool ckpt = sc.checkpoint_every > 0 && st.step % sc.checkpoint_every == 0 && !last;
            if (!ckpt && (st.step % o.checksum_every == 0 || stop)) check_parameters("after");
            if (lead) {
                nlohmann::json rec = {{"kind", "train"}, {"epoch", epoch}, {"step", st.step}, {"batch", b},
                                      {"windows", count}, {"lr", opt.lr()}};
                nlohmann::json loss = nlohmann::json::object();
                std::vector<std::pair<std::string, double>> shown;
                for (const auto& [name, v] : values) loss[name] = v;
                for (const auto& [name, v] : values) shown.emplace_back(name == "total" ? "loss" : name, v);
                rec["loss"] = loss;
                if (grad_norm >= 0) rec["grad_norm"] = grad_norm;
                rec["seconds"] = elapsed();
                log->write(rec);
                progress.update(epoch, sc.epochs, st.step, shown, b + 1 == per_epoch);
            }
            if (ckpt) checkpoint(epoch, b + 1, false);
            if (stop) {
                progress.message("[" + stage + "] stopped after step " + std::to_string(st.step) +
                                 " (--max-steps); continue with --resume");
                finish_counts();
                return res;
            }
        }
        if (validate) {
            const std::map<std::string, double> v = validation_means(task, B, comm);
            nlohmann::json loss = nlohmann::json::object();
            std::string text = "[" + stage + "] epoch " + std::to_string(epoch + 1) + "/" + std::to_string(sc.epochs) +
                               " validation:";
            char buf[64];
            for (const auto& [name, x] : v) {
                loss[name] = x;
                std::snprintf(buf, sizeof buf, " %s %.5g", name.c_str(), x);
                text += buf;
            }
            res.last_validation = loss;
            if (lead) {
                log->write({{"kind", "validation"}, {"epoch", epoch}, {"step", st.step}, {"windows", task.num_windows(true)},
                            {"loss", loss}, {"seconds", elapsed()}});
                if (sc.keep_best && v.count("total") && v.at("total") < best_total) {
                    best_total = v.at("total");
                    model::save_model(best_path, m, *o.config, model_meta());
                    write_text_atomic(best_json, nlohmann::json{{"epoch", epoch + 1}, {"step", st.step},
                                                                {"validation_total", best_total}}.dump() + "\n");
                    text += " (best so far: kept)";
                }
                progress.message(text);
            }
        }
        write_curves();
    }
    progress.finish();
    checkpoint(sc.epochs, 0, true);
    if (lead) {
        if (sc.keep_best && std::filesystem::exists(best_path)) {
            std::filesystem::copy_file(best_path, res.model_path, std::filesystem::copy_options::overwrite_existing);
            const nlohmann::json bj = read_json_file(best_json);
            out << o.run_dir << ": kept the weights of epoch " << bj.at("epoch").get<int64_t>() << " (lowest validation total "
                << bj.at("validation_total").get<double>() << ", " << kBestFile << ")\n";
        } else {
            model::save_model(res.model_path, m, *o.config, model_meta());
        }
    }
    res.finished = true;
    finish_counts();
    return res;
}

}  // namespace sparsepose::train
