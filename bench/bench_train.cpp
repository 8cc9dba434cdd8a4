// bench_train: training throughput (windows per second) of one full optimizer step of each stage at
// paper size (configs/paper.json model sizes), at 1 and 2 threads:
//
//   prior     MotionPrior (d 512, 8 + 8 layers), batch 32, T = 60: prior_objective (rot + FK pos) + AdamW
//   sparse    SparseMotionEncoder against the frozen prior, batch 32, T = 60: sparse_objective (latent) + AdamW
//   sequence  SequenceModel (LSTM 3 x 128, E 64), batch 128 with 84-frame windows (the authors' training
//             window, as the authors' code): sequence_objective (rot + pos + vel + motion loss through the
//             frozen full encoder over the last 60 frames) + Adam
//
// One step = zero_grad + forward + backward + (clipping off) + optimizer step, on synthetic inputs (random
// 6D poses and sparse signals; the arithmetic does not depend on the values). The batch gathering and
// augmentation of the real trainer are not included (they cost < 1 % at this size). The forward pass's
// random draws (dropout, attention dropout, VAE noise) are batch-keyed per window as in the trainer
// (train/trainer.hpp, core/rng.hpp), so they are drawn the way training draws them.
//
//   bench_train [--steps N] [--stage prior|sparse|sequence] [--threads T] [--config CFG.json [--seq-frames S]]
//
// --config measures another config's sizes instead (e.g. configs/small.json, with its train batch sizes
// and S = its window unless --seq-frames is given).
// Each figure: --steps timed steps (default 3) after one warm-up step; the median step time is reported.
// Malloc is tuned as in the tool (core/malloc_tuning.hpp). Check `uptime` first: on a loaded machine the
// wall-clock figures are meaningless; CPU seconds per step are printed as well.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <string>
#include <vector>

#include <sparsepose/core/parallel.hpp>
#include <sparsepose/model/config.hpp>
#include <sparsepose/model/losses.hpp>
#include <sparsepose/model/motion_prior.hpp>
#include <sparsepose/model/sequence_model.hpp>
#include <sparsepose/model/sparse_encoder.hpp>
#include <sparsepose/optim/adam.hpp>
#include <sparsepose/train/train_config.hpp>
#include <sparsepose/version.hpp>

#include <sparsepose/core/malloc_tuning.hpp>

#include "bench_registry.hpp"

SPARSEPOSE_BENCH_BEGIN(train)
namespace sp = sparsepose;

namespace {

double cpu_seconds() { return static_cast<double>(std::clock()) / CLOCKS_PER_SEC; }

sp::Tensor<float> random_poses(sp::Rng& rng, int64_t B, int64_t T) {
    sp::Tensor<float> x(sp::Shape{B, T, 132});
    for (int64_t i = 0; i < x.numel(); ++i) x[i] = static_cast<float>(((i % 6) == 0 || (i % 6) == 4 ? 1.0 : 0.0) + 0.3 * rng.normal());
    return x;
}
sp::Tensor<float> random_tensor(sp::Rng& rng, const sp::Shape& s) {
    sp::Tensor<float> x(s);
    for (int64_t i = 0; i < x.numel(); ++i) x[i] = static_cast<float>(rng.normal());
    return x;
}

// The trainer's batch-keyed draws for one forward pass of a B-window batch (a new key per step).
class KeyedDraws {
public:
    KeyedDraws(sp::Rng& rng, int64_t B) : rng_(rng) { rng_.set_batch_key({++counter(), 0, B}); }
    ~KeyedDraws() { rng_.clear_batch_key(); }
    KeyedDraws(const KeyedDraws&) = delete;
    KeyedDraws& operator=(const KeyedDraws&) = delete;

private:
    static uint64_t& counter() {
        static uint64_t n = 0;
        return n;
    }
    sp::Rng& rng_;
};

struct Figure {
    double wall_s, cpu_s;
};

template <class Step>
Figure time_steps(int steps, Step&& step) {
    step();  // warm-up
    std::vector<double> wall, cpu;
    for (int i = 0; i < steps; ++i) {
        const auto t0 = std::chrono::steady_clock::now();
        const double c0 = cpu_seconds();
        step();
        cpu.push_back(cpu_seconds() - c0);
        wall.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    }
    std::sort(wall.begin(), wall.end());
    std::sort(cpu.begin(), cpu.end());
    return {wall[wall.size() / 2], cpu[cpu.size() / 2]};
}

}  // namespace

int main(int argc, char** argv) {
    sp::tune_malloc_for_training();
    int steps = 3;
    std::string only;
    std::vector<int> thread_counts = {1, 2};
    std::string config_path = SPARSEPOSE_SOURCE_DIR "/configs/paper.json";
    bool paper = true;
    int64_t seq_frames = 84;
    for (int i = 1; i < argc; ++i) {
        const std::string a = argv[i];
        if (a == "--steps" && i + 1 < argc) steps = std::max(1, std::atoi(argv[++i]));
        else if (a == "--stage" && i + 1 < argc) only = argv[++i];
        else if (a == "--threads" && i + 1 < argc) thread_counts = {std::max(1, std::atoi(argv[++i]))};
        else if (a == "--config" && i + 1 < argc) config_path = argv[++i], paper = false;
        else if (a == "--seq-frames" && i + 1 < argc) seq_frames = std::max(2, std::atoi(argv[++i]));
        else {
            std::fprintf(stderr,
                         "usage: bench_train [--steps N] [--stage prior|sparse|sequence] [--threads T] [--config CFG.json "
                         "[--seq-frames S]]\n");
            return 2;
        }
    }
    const sp::model::Config cfg = sp::model::read_config(config_path);
    const sp::train::TrainConfig tc = sp::train::parse_train_config(cfg);
    const sp::body::Skeleton sk = sp::body::Skeleton::make(cfg.body);
    // Paper: prior and sparse batch 32 (the figures), sequence batch 128 with 84-frame windows.
    const int64_t prior_batch = paper ? 32 : tc.prior.batch, sparse_batch = paper ? 32 : tc.sparse.batch;
    const int64_t seq_batch = paper ? 128 : tc.sequence.batch;
    if (!paper && seq_frames == 84) seq_frames = cfg.window;
    std::printf("bench_train (sparsepose %s): one training step of %s, median of %d\n", sp::version_string(),
                config_path.c_str(), steps);
    std::printf("%-9s %6s %7s %8s %10s %10s %12s\n", "stage", "batch", "frames", "threads", "s/step", "cpu s/step",
                "windows/s");
    sp::Rng rng(1);
    for (int threads : thread_counts) {
        sp::set_num_threads(threads);
        if (only.empty() || only == "prior") {
            sp::model::MotionPrior<float> prior(cfg);
            sp::optim::Adam<float> opt(prior.store(), sp::optim::adamw_options(1e-4, 0.01));
            const int64_t B = prior_batch, T = cfg.window;
            const sp::Tensor<float> x = random_poses(rng, B, T);
            const sp::Tensor<float> mask = sp::model::all_frames<float>(B, T);
            const Figure f = time_steps(steps, [&] {
                prior.store().zero_grad();
                sp::model::LossTerms<float> terms;
                {
                    KeyedDraws keyed(prior.store().rng(), B);
                    terms = sp::model::prior_objective(prior, sp::Var<float>::constant(x), mask, sk, cfg.loss);
                }
                sp::backward(terms.total);
                opt.step();
            });
            std::printf("%-9s %6lld %7lld %8d %10.3f %10.3f %12.1f\n", "prior", static_cast<long long>(B),
                        static_cast<long long>(T), threads, f.wall_s, f.cpu_s, B / f.wall_s);
        }
        if (only.empty() || only == "sparse") {
            sp::model::MotionPrior<float> prior(cfg);
            prior.freeze();
            prior.set_training(false);
            sp::model::SparseMotionEncoder<float> enc(cfg);
            sp::optim::Adam<float> opt(enc.store(), sp::optim::adamw_options(1e-4, 0.01));
            const int64_t B = sparse_batch, T = cfg.window;
            const sp::Tensor<float> motion = random_poses(rng, B, T);
            const sp::Tensor<float> sparse = random_tensor(rng, sp::Shape{B, T, 54});
            const sp::Tensor<float> mask = sp::model::all_frames<float>(B, T);
            const Figure f = time_steps(steps, [&] {
                enc.store().zero_grad();
                sp::model::LossTerms<float> terms;
                {
                    KeyedDraws keyed(enc.store().rng(), B);
                    terms = sp::model::sparse_objective(enc, prior, sp::Var<float>::constant(sparse), motion, mask, sk, cfg.loss);
                }
                sp::backward(terms.total);
                opt.step();
            });
            std::printf("%-9s %6lld %7lld %8d %10.3f %10.3f %12.1f\n", "sparse", static_cast<long long>(B),
                        static_cast<long long>(T), threads, f.wall_s, f.cpu_s, B / f.wall_s);
        }
        if (only.empty() || only == "sequence") {
            sp::model::MotionPrior<float> prior(cfg);
            prior.freeze();
            prior.set_training(false);
            sp::model::SequenceModel<float> seq(cfg);
            sp::optim::Adam<float> opt(seq.store(), sp::optim::adam_options(0.002));
            const int64_t B = seq_batch, S = seq_frames, D = cfg.model.sparse.d_model;
            const sp::Tensor<float> truth = random_poses(rng, B, S);
            const sp::Tensor<float> x = random_tensor(rng, sp::Shape{B, S, 54});
            const sp::Tensor<float> lat = random_tensor(rng, sp::Shape{B, S, D});
            const sp::Tensor<float> real = sp::model::all_frames<float>(B, S);
            const Figure f = time_steps(steps, [&] {
                seq.store().zero_grad();
                KeyedDraws keyed(seq.store().rng(), B);
                const bool emb = cfg.model.sequence.motion_embedding;  // false: No Motion Prior
                auto terms = sp::model::sequence_objective(seq, cfg.loss.motion > 0 ? &prior.encoder() : nullptr,
                                                           sp::Var<float>::constant(x),
                                                           emb ? sp::Var<float>::constant(lat) : sp::Var<float>(), truth,
                                                           real, sk, cfg.loss);
                sp::backward(terms.total);
                opt.step();
            });
            std::printf("%-9s %6lld %7lld %8d %10.3f %10.3f %12.1f\n", "sequence", static_cast<long long>(B),
                        static_cast<long long>(S), threads, f.wall_s, f.cpu_s, B / f.wall_s);
        }
        std::fflush(stdout);
    }
    return 0;
}

SPARSEPOSE_BENCH_END(train)
