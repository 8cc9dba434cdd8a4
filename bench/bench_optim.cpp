// bench_optim: one Adam / AdamW step over a 17 M-parameter float store (the size of issue 3's benchmark),
// clip_grad_norm over the same gradients, and saving / loading those weights in the weights format.
//
//   bench_optim [--params N] [--reps R]
//
// Prints, per thread count (1 and 2): the median time of one step (ms) and the memory traffic it implies
// (GB/s: Adam reads p, g, m, v and writes p, m, v = 7 x 4 bytes per parameter; the finite-gradient
// check reads g once more), with and without the finite-gradient check; then clip_grad_norm and the
// save / load round trip (single thread, file in the temp directory). Wall-clock on a shared 2-vCPU VM is
// noisy: check `uptime` first.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include <sparsepose/core/parallel.hpp>
#include <sparsepose/core/rng.hpp>
#include <sparsepose/io/weights.hpp>
#include <sparsepose/optim/adam.hpp>
#include <sparsepose/optim/clip_grad.hpp>

#include "bench_registry.hpp"

SPARSEPOSE_BENCH_BEGIN(optim)
namespace sp = sparsepose;

namespace {

template <class F>
double median_ms(int reps, F&& f) {
    std::vector<double> t;
    for (int r = 0; r < reps; ++r) {
        const auto a = std::chrono::steady_clock::now();
        f();
        const auto b = std::chrono::steady_clock::now();
        t.push_back(std::chrono::duration<double, std::milli>(b - a).count());
    }
    std::sort(t.begin(), t.end());
    return t[t.size() / 2];
}

}  // namespace

int main(int argc, char** argv) {
    int64_t n_params = 17000000;
    int reps = 9;
    for (int i = 1; i + 1 < argc; i += 2) {
        const std::string a = argv[i];
        if (a == "--params") n_params = std::atoll(argv[i + 1]);
        else if (a == "--reps") reps = std::atoi(argv[i + 1]);
        else {
            std::fprintf(stderr, "usage: bench_optim [--params N] [--reps R]\n");
            return 2;
        }
    }
    if (n_params < 1000 || reps < 1) {
        std::fprintf(stderr, "bench_optim: --params must be >= 1000 and --reps >= 1\n");
        return 2;
    }
    // A transformer-like mix of parameter sizes: [512, 512] blocks plus small vectors, up to n_params.
    sp::nn::ParameterStore<float> store;
    int64_t total = 0;
    for (int k = 0; total < n_params; ++k) {
        const int64_t rows = std::min<int64_t>(512, (n_params - total + 511) / 512);
        store.add("block" + std::to_string(k) + ".weight", sp::Shape{rows, 512});
        total += rows * 512;
        if (total < n_params) {
            store.add("block" + std::to_string(k) + ".bias", sp::Shape{512});
            total += 512;
        }
    }
    store.finalize();
    sp::Rng rng(1);
    for (int64_t i = 0; i < store.numel(); ++i) {
        store.values()[i] = static_cast<float>(rng.normal());
        store.grads()[i] = static_cast<float>(0.01 * rng.normal());
    }
    std::printf("bench_optim: %lld parameters in %zu tensors (float), median of %d\n\n",
                static_cast<long long>(store.numel()), store.size(), reps);
    std::printf("%-36s %8s %10s %10s\n", "what", "threads", "ms", "GB/s");
    const double bytes = 7.0 * 4.0 * static_cast<double>(store.numel());
    for (int threads : {1, 2}) {
        sp::set_num_threads(threads);
        for (bool check : {true, false}) {
            for (bool decoupled : {false, true}) {
                sp::optim::AdamOptions o = decoupled ? sp::optim::adamw_options(1e-4, 0.01) : sp::optim::adam_options(1e-4);
                o.check_finite = check;
                sp::optim::Adam<float> opt(store, o);
                opt.step();  // warm-up (first touch of m, v)
                const double ms = median_ms(reps, [&] { opt.step(); });
                const double traffic = bytes + (check ? 4.0 * static_cast<double>(store.numel()) : 0.0);
                std::printf("%-36s %8d %10.2f %10.1f\n",
                            (std::string(decoupled ? "AdamW step" : "Adam step") + (check ? " (finite check)" : "")).c_str(),
                            threads, ms, traffic / (ms * 1e6));
            }
        }
    }
    sp::set_num_threads(1);
    const double clip_ms = median_ms(reps, [&] { sp::optim::clip_grad_norm(store, 1e9); });
    std::printf("%-36s %8d %10.2f %10.1f\n", "clip_grad_norm (no clipping)", 1, clip_ms,
                4.0 * static_cast<double>(store.numel()) / (clip_ms * 1e6));
    const std::string path = (std::filesystem::temp_directory_path() / "sparsepose_bench_optim.safetensors").string();
    const double save_ms = median_ms(std::min(reps, 3), [&] { sp::io::save_weights(path, store); });
    const double load_ms = median_ms(std::min(reps, 3), [&] { sp::io::load_weights(path, store); });
    const double file_mb = static_cast<double>(std::filesystem::file_size(path)) / 1e6;
    std::printf("%-36s %8d %10.2f %10.1f\n", "save_weights", 1, save_ms, file_mb / save_ms);
    std::printf("%-36s %8d %10.2f %10.1f\n", "load_weights (validate + copy)", 1, load_ms, file_mb / load_ms);
    std::filesystem::remove(path);
    return 0;
}

SPARSEPOSE_BENCH_END(optim)
