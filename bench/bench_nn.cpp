// bench_nn: forward and forward+backward time of the paper-size layers, float32, at 1 and 2 threads.
//   encoder: 8 post-norm GELU layers, d 512, 4 heads, feed-forward 1024, 61 tokens, batch 1 and 32
//   decoder: the same layers with a 1-token memory and 60 queries, batch 1 and 32
//   LSTM:    3 layers, input 118, hidden 128 and 256, 60 steps, batch 1 and 128
// Forward runs in eval mode under NoGradGuard (no tape); forward+backward runs in training mode with
// dropout 0.1 (encoder / decoder; LSTM 0.2 as the paper) and a random upstream gradient.
// Prints the median wall time of the repetitions, its spread (IQR / median), GFLOP/s (backward counted as
// 2x the forward multiply-adds) and the process CPU time per repetition (all threads; on a loaded machine
// the 1-thread CPU time is the better estimate of the unloaded wall time).
// Usage: bench_nn [--quick] [--forward] [--reps N] [--threads N] [--hidden H] [--only encoder|decoder|lstm]
#include <algorithm>
#include <chrono>
#include <ctime>
#include <cstdio>
#include <cstring>
#include <functional>
#include <string>
#include <vector>

#include <sparsepose/nn/lstm.hpp>
#include <sparsepose/nn/transformer_decoder.hpp>
#include <sparsepose/nn/transformer_encoder.hpp>

#include "bench_registry.hpp"

SPARSEPOSE_BENCH_BEGIN(nn)
using namespace sparsepose;
using namespace sparsepose::nn;

namespace {

struct Timing {
    double median_ms = 0, iqr_rel = 0, cpu_ms = 0;
};

double process_cpu_ms() {
    timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

Timing time_it(int reps, const std::function<void()>& f) {
    // Warm-up (threads, allocator, caches, clock): at least 3 calls and 0.3 s.
    const auto w0 = std::chrono::steady_clock::now();
    for (int i = 0; i < 3 || std::chrono::steady_clock::now() - w0 < std::chrono::milliseconds(300); ++i) f();
    std::vector<double> ms;
    const double cpu0 = process_cpu_ms();
    for (int r = 0; r < reps; ++r) {
        auto t0 = std::chrono::steady_clock::now();
        f();
        auto t1 = std::chrono::steady_clock::now();
        ms.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
    }
    const double cpu = (process_cpu_ms() - cpu0) / reps;
    std::sort(ms.begin(), ms.end());
    Timing t;
    t.cpu_ms = cpu;
    t.median_ms = ms[ms.size() / 2];
    t.iqr_rel = (ms[(ms.size() * 3) / 4] - ms[ms.size() / 4]) / t.median_ms;
    return t;
}

Tensor<float> random(const Shape& s, uint64_t seed) {
    Rng r(seed);
    Tensor<float> t(s);
    for (int64_t i = 0; i < t.numel(); ++i) t[i] = static_cast<float>(r.uniform(-1.0, 1.0));
    return t;
}

void row(const char* what, int64_t batch, int threads, const char* pass, const Timing& t, double gflop) {
    std::printf("%-26s %6lld %4d  %-8s %10.3f ms (iqr %5.1f%%) %8.1f GFLOP/s  cpu %9.3f ms\n", what,
                static_cast<long long>(batch), threads, pass, t.median_ms, 100 * t.iqr_rel, gflop / (t.median_ms * 1e-3),
                t.cpu_ms);
}

TransformerLayerConfig paper_layer() {
    TransformerLayerConfig c;
    c.d_model = 512;
    c.nhead = 4;
    c.dim_feedforward = 1024;
    c.dropout = 0.1;
    c.activation = Activation::gelu;
    c.norm_first = false;
    return c;
}

// Multiply-adds x 2 of one forward.
double encoder_flops(int64_t B, int64_t T, int64_t E, int64_t F, int64_t L) {
    return double(L) * B * T * (2.0 * E * (3 * E + E + 2 * F) + 4.0 * T * E);
}
double decoder_flops(int64_t B, int64_t Tq, int64_t Tm, int64_t E, int64_t F, int64_t L) {
    const double self = Tq * (2.0 * E * 4 * E + 4.0 * Tq * E);
    const double cross = Tq * (2.0 * E * 2 * E + 4.0 * Tm * E) + Tm * 2.0 * E * 2 * E;
    return double(L) * B * (self + cross + Tq * 4.0 * E * F);
}
double lstm_flops(int64_t B, int64_t T, int64_t I, int64_t H, int64_t L) {
    double f = 0;
    for (int64_t l = 0; l < L; ++l) f += 2.0 * 4 * H * ((l == 0 ? I : H) + H);
    return f * B * T;
}

}  // namespace

int main(int argc, char** argv) {
    bool quick = false, forward_only = false;
    int reps = 15;
    std::string only;
    std::vector<int> thread_counts{1, 2};
    std::vector<int64_t> hidden_sizes{128, 256};
    for (int i = 1; i < argc; ++i) {
        if (!std::strcmp(argv[i], "--quick")) quick = true;
        else if (!std::strcmp(argv[i], "--reps") && i + 1 < argc) reps = std::atoi(argv[++i]);
        else if (!std::strcmp(argv[i], "--only") && i + 1 < argc) only = argv[++i];
        else if (!std::strcmp(argv[i], "--threads") && i + 1 < argc) thread_counts = {std::atoi(argv[++i])};
        else if (!std::strcmp(argv[i], "--forward")) forward_only = true;
        else if (!std::strcmp(argv[i], "--hidden") && i + 1 < argc) hidden_sizes = {std::atoll(argv[++i])};
        else {
            std::fprintf(stderr, "usage: bench_nn [--quick] [--forward] [--reps N] [--threads N] [--hidden H] [--only encoder|decoder|lstm]\n");
            return 2;
        }
    }
    const int big_reps = quick ? 3 : std::max(3, reps / 3);
    std::printf("bench_nn: float32, median of %d reps (%d for the large batches); %s\n", reps, big_reps,
                openmp_enabled() ? "OpenMP" : "no OpenMP");
    std::printf("%-26s %6s %4s  %-8s %13s\n", "model", "batch", "thr", "pass", "median wall time");

    const TransformerLayerConfig cfg = paper_layer();
    const int64_t E = cfg.d_model, F = cfg.dim_feedforward;
    for (int threads : thread_counts) {
        set_num_threads(threads);
        if (only.empty() || only == "encoder") {
            ParameterStore<float> store;
            TransformerEncoder<float> enc(store, "", cfg, 8);
            store.finalize();
            for (int64_t B : {int64_t(1), int64_t(32)}) {
                if (quick && B > 1) continue;
                const int n = B == 1 ? reps : big_reps;
                const Tensor<float> x = random(Shape{B, 61, E}, 1);
                const Tensor<float> up = random(Shape{B, 61, E}, 2);
                const double fl = encoder_flops(B, 61, E, F, 8) * 1e-9;
                store.set_training(false);
                row("encoder 8x512 T61", B, threads, "forward", time_it(n, [&] {
                        NoGradGuard ng;
                        enc.forward(Var<float>::constant(x));
                    }), fl);
                store.set_training(true);
                if (!forward_only) row("encoder 8x512 T61", B, threads, "fwd+bwd", time_it(n, [&] {
                        store.zero_grad();
                        Var<float> y = enc.forward(Var<float>::constant(x));
                        backward(y, up);
                    }), 3 * fl);
            }
        }
        if (only.empty() || only == "decoder") {
            ParameterStore<float> store;
            TransformerDecoder<float> dec(store, "", cfg, 8);
            store.finalize();
            for (int64_t B : {int64_t(1), int64_t(32)}) {
                if (quick && B > 1) continue;
                const int n = B == 1 ? reps : big_reps;
                const Tensor<float> q = random(Shape{B, 60, E}, 3);
                const Tensor<float> mem = random(Shape{B, 1, E}, 4);
                const Tensor<float> up = random(Shape{B, 60, E}, 5);
                const double fl = decoder_flops(B, 60, 1, E, F, 8) * 1e-9;
                store.set_training(false);
                row("decoder 8x512 Tq60 mem1", B, threads, "forward", time_it(n, [&] {
                        NoGradGuard ng;
                        dec.forward(Var<float>::constant(q), Var<float>::constant(mem));
                    }), fl);
                store.set_training(true);
                if (!forward_only) row("decoder 8x512 Tq60 mem1", B, threads, "fwd+bwd", time_it(n, [&] {
                        store.zero_grad();
                        Var<float> y = dec.forward(Var<float>::constant(q), Var<float>::constant(mem));
                        backward(y, up);
                    }), 3 * fl);
            }
        }
        if (only.empty() || only == "lstm") {
            for (int64_t H : hidden_sizes) {
                ParameterStore<float> store;
                LstmConfig lc;
                lc.input_size = 118;
                lc.hidden_size = H;
                lc.num_layers = 3;
                lc.dropout = 0.2;
                LSTM<float> lstm(store, "", lc);
                store.finalize();
                for (int64_t B : {int64_t(1), int64_t(128)}) {
                    if (quick && B > 1) continue;
                    const int n = B == 1 ? reps * 20 : big_reps;
                    const Tensor<float> x = random(Shape{B, 60, 118}, 6);
                    const Tensor<float> up = random(Shape{B, 60, H}, 7);
                    const double fl = lstm_flops(B, 60, 118, H, 3) * 1e-9;
                    const std::string name = "lstm 3x" + std::to_string(H) + " T60 I118";
                    store.set_training(false);
                    row(name.c_str(), B, threads, "forward", time_it(n, [&] {
                            NoGradGuard ng;
                            lstm.forward(Var<float>::constant(x));
                        }), fl);
                    store.set_training(true);
                    if (!forward_only) row(name.c_str(), B, threads, "fwd+bwd", time_it(n, [&] {
                            store.zero_grad();
                            LstmResult<float> r = lstm.forward(Var<float>::constant(x));
                            backward(r.y, up);
                        }), 3 * fl);
                }
            }
        }
    }
    return 0;
}

SPARSEPOSE_BENCH_END(nn)
