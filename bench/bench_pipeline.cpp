// bench_pipeline: per-frame inference cost of the paper-size pipeline at batch 1, float32, random weights,
// at 1 and 2 threads (issue 5 item 7; target <= 10 ms per frame at 2 threads, ONNX Runtime: 12.3 ms).
// One frame of the tracker = 
//   sparse encoder over the 60-frame window ending at t      [1, 60, 54] -> M*_t [1, 512]
//   (the latents of the earlier frames of the window are cached from their own frames)
//   embedding + sequence model over the last S = 60 frames     [1, 60, 54] + [1, 60, 512] -> [1, 60, 132]
//   from a zero state, Gram-Schmidt of the last step (22 rotations)
// in eval mode under NoGradGuard. Prints the median wall time, the IQR / median and the CPU time per frame.
// Usage: bench_pipeline [--reps N] [--config configs/paper.json]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <functional>
#include <string>
#include <vector>

#include <sparsepose/body/rotations.hpp>
#include <sparsepose/core/parallel.hpp>
#include <sparsepose/model/config.hpp>
#include <sparsepose/model/sequence_model.hpp>
#include <sparsepose/model/sparse_encoder.hpp>

#include "bench_registry.hpp"

SPARSEPOSE_BENCH_BEGIN(pipeline)
using namespace sparsepose;

namespace {

double process_cpu_ms() {
    timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

struct Timing {
    double median_ms = 0, iqr_rel = 0, cpu_ms = 0;
};

Timing time_it(int reps, const std::function<void()>& f) {
    f();
    f();
    std::vector<double> ms;
    const double cpu0 = process_cpu_ms();
    for (int r = 0; r < reps; ++r) {
        auto t0 = std::chrono::steady_clock::now();
        f();
        ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    }
    Timing t;
    t.cpu_ms = (process_cpu_ms() - cpu0) / reps;
    std::sort(ms.begin(), ms.end());
    t.median_ms = ms[ms.size() / 2];
    t.iqr_rel = (ms[(ms.size() * 3) / 4] - ms[ms.size() / 4]) / t.median_ms;
    return t;
}

Tensor<float> random(const Shape& s, uint64_t seed) {
    Rng r(seed);
    Tensor<float> t(s);
    for (int64_t i = 0; i < t.numel(); ++i) t[i] = static_cast<float>(r.normal());
    return t;
}

}  // namespace

int main(int argc, char** argv) {
    int reps = 30;
    std::string config = std::string(SPARSEPOSE_SOURCE_DIR) + "/configs/paper.json";
    for (int i = 1; i < argc; ++i) {
        if (!std::strcmp(argv[i], "--reps") && i + 1 < argc) reps = std::max(3, std::atoi(argv[++i]));
        else if (!std::strcmp(argv[i], "--config") && i + 1 < argc) config = argv[++i];
        else {
            std::fprintf(stderr, "usage: bench_pipeline [--reps N] [--config FILE]\n");
            return 2;
        }
    }
    const model::Config cfg = model::read_config(config);
    model::SparseMotionEncoder<float> enc(cfg);
    model::SequenceModel<float> seq(cfg);
    enc.set_training(false);
    seq.set_training(false);
    const int64_t W = enc.window(), S = cfg.window, D = enc.d_model();
    std::printf("pipeline '%s': sparse encoder %lld params (d %lld, %lld layers, window %lld), sequence model %lld params "
                "(hidden %lld, %lld layers, S %lld), batch 1, float32\n",
                cfg.name.c_str(), static_cast<long long>(enc.num_parameters()), static_cast<long long>(D),
                static_cast<long long>(cfg.model.sparse.layers), static_cast<long long>(W),
                static_cast<long long>(seq.num_parameters()), static_cast<long long>(cfg.model.sequence.hidden),
                static_cast<long long>(cfg.model.sequence.layers), static_cast<long long>(S));
    const Tensor<float> window = random(Shape{1, W, 54}, 1);
    const Tensor<float> x = random(Shape{1, S, 54}, 2);
    Tensor<float> latents = random(Shape{1, S, D}, 3);
    float rot[22 * 9];
    auto sparse_step = [&] {
        NoGradGuard ng;
        Var<float> m = enc.forward(Var<float>::constant(window));
        std::copy(m.value().data(), m.value().data() + D, latents.data() + (S - 1) * D);
    };
    auto seq_step = [&] {
        NoGradGuard ng;
        Var<float> y = seq.forward(Var<float>::constant(x), Var<float>::constant(latents));
        for (int j = 0; j < 22; ++j) body::rot6d_to_matrix<float>(y.value().data() + (S - 1) * 132 + 6 * j, rot + 9 * j);
    };
    auto frame = [&] {
        sparse_step();
        seq_step();
    };
    std::printf("%-8s %-22s %10s %8s %10s\n", "threads", "part", "median ms", "IQR/med", "CPU ms");
    for (int threads : {1, 2}) {
        set_num_threads(threads);
        const Timing a = time_it(reps, sparse_step), b = time_it(reps, seq_step), c = time_it(reps, frame);
        std::printf("%-8d %-22s %10.2f %8.2f %10.2f\n", threads, "sparse encoder", a.median_ms, a.iqr_rel, a.cpu_ms);
        std::printf("%-8d %-22s %10.2f %8.2f %10.2f\n", threads, "embedding + LSTM + GS", b.median_ms, b.iqr_rel, b.cpu_ms);
        std::printf("%-8d %-22s %10.2f %8.2f %10.2f\n", threads, "whole frame", c.median_ms, c.iqr_rel, c.cpu_ms);
    }
    std::printf("target: <= 10 ms per frame at 2 threads (ONNX Runtime: 12.3 ms)\n");
    return 0;
}

SPARSEPOSE_BENCH_END(pipeline)
