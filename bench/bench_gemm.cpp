// bench_gemm: float32 speed of sparsepose::gemm on the models' shapes, against this machine's FMA peak.
//
//   bench_gemm [--reps N] [--min-ms MS] [--shape MxKxN] [--threads T] [--best] [--cpu-time]
//
// Prints, in this order:
//  1. the float32 FMA peak measured with a small loop (independent accumulators, plain C++ the compiler
//     vectorises), on 1 thread and on every thread of the team (the 2-core figure); and, when the CPU has
//     AVX512_BF16, the bf16 dot-product peak (a loop of vdpbf16ps on 12 independent accumulators: 32
//     bf16 products summed into 16 float32 lanes per instruction, 64 flops);
//  2. per GEMM shape (M x K)(K x N) and layout: GFLOP/s of sparsepose::gemm at 1 and 2 threads and as a
//     share of the 1-core / 2-core peak, plus plain single-thread Eigen (`c.noalias() = a * b`) measured in
//     the same run and the ratio gemm(2 threads) / Eigen(1 thread);
//  3. the pre-packed GEMM of the runtime (kernels::gemm_packed, y = x W^T with W packed once) on the
//     per-frame and training shapes, on every kernel path the CPU has (avx512, avx2, portable), at 1 and
//     2 threads with the share of the peak; validated against gemm_packed_ref first;
//  4. the per-frame products again with the weights coming from MEMORY, as in a frame (a paper-size model's
//     weights, 32 MB in bf16 and 64 MB in fp32, do not stay in the caches): each call takes the next of
//     enough copies of the weight to fill 96 MB, beside the same product on one cache-resident copy
//     (panel_kernels.hpp prefetches the next column group's weights for this case);
//  5. the per-op overhead of a tiny op through the tape (add of two [4] tensors), recording and under
//     NoGradGuard, in ns/op.
// Every figure is the median over --reps repetitions (default 11), each repetition running for at least
// --min-ms milliseconds (default 30). Wall-clock on a shared 2-vCPU VM is noisy: check `uptime` first.
// --best reports the fastest repetition instead of the median: on a machine that other jobs keep busy
// (a 2-thread region stalls whenever one of its threads is descheduled) it estimates the uncontended speed.
// --cpu-time times every thread's own work with its thread CPU clock (CLOCK_THREAD_CPUTIME_ID) and takes
// the slowest thread of a region, so time a thread spends descheduled by other jobs does not count. For the
// multi-threaded gemm column it runs gemm's own panel plan through an identical region (gemm.hpp's driver
// with a clock around each thread's panels). Fork/join, waiting and descheduled time are left out, the cache
// misses other jobs cause are not, so on a busy machine it is an estimate, not a bound. The tape overhead is
// always wall-clock.
// Each result of gemm is validated against gemm_ref (outside the timing) before it is timed.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <functional>
#include <string>
#include <vector>

#include <sparsepose/core/gemm.hpp>
#include <sparsepose/core/kernels/packed_gemm.hpp>
#include <sparsepose/core/ops/binary.hpp>
#include <sparsepose/core/rng.hpp>
#include <sparsepose/core/thread_pool.hpp>
#include <sparsepose/version.hpp>

#include "bench_registry.hpp"

SPARSEPOSE_BENCH_BEGIN(gemm)
namespace sp = sparsepose;

namespace {

struct Options {
    int reps = 11;
    double min_ms = 30;
    std::string shape;  // only this MxKxN when set
    int threads = 2;    // the "2 threads" column
    bool best = false;      // report the fastest repetition instead of the median
    bool cpu_time = false;  // per-thread CPU time instead of wall-clock (see the top of this file)
};

using Clock = std::chrono::steady_clock;

// Keeps the optimiser from dropping a result.
volatile float g_sink = 0;

// The calling thread's CPU time in seconds (wall-clock where POSIX thread clocks are missing).
double thread_seconds() {
#if defined(CLOCK_THREAD_CPUTIME_ID)
    timespec t{};
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
    return double(t.tv_sec) + 1e-9 * double(t.tv_nsec);
#else
    return std::chrono::duration<double>(Clock::now().time_since_epoch()).count();
#endif
}

double pick(const Options& opt, std::vector<double>& per_call) {
    if (opt.best) return *std::min_element(per_call.begin(), per_call.end());
    std::nth_element(per_call.begin(), per_call.begin() + per_call.size() / 2, per_call.end());
    return per_call[per_call.size() / 2];
}

// Seconds per call of `timed`, which runs one call and returns the seconds it took by its own clock:
// median (or smallest) over opt.reps repetitions of >= opt.min_ms of measured time each.
double self_timed_per_call(const Options& opt, const std::function<double()>& timed) {
    timed();  // warm up
    std::vector<double> per_call;
    for (int r = 0; r < opt.reps; ++r) {
        double sum = 0;
        int64_t calls = 0;
        while (sum * 1e3 < opt.min_ms) {
            sum += timed();
            ++calls;
        }
        per_call.push_back(sum / double(calls));
    }
    return pick(opt, per_call);
}

// Median (or, with --best, smallest) seconds per call of fn, over opt.reps repetitions of >= opt.min_ms each;
// wall-clock, or the calling thread's CPU time with --cpu-time.
double time_per_call(const Options& opt, const std::function<void()>& fn) {
    if (opt.cpu_time)
        return self_timed_per_call(opt, [&] {
            const double t0 = thread_seconds();
            fn();
            return thread_seconds() - t0;
        });
    // Warm up (first touch, OpenMP thread creation) and size the inner loop.
    fn();
    int64_t inner = 1;
    for (;;) {
        auto t0 = Clock::now();
        for (int64_t i = 0; i < inner; ++i) fn();
        double ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
        if (ms >= opt.min_ms / 4 || inner > (int64_t(1) << 30)) {
            inner = std::max<int64_t>(1, int64_t(double(inner) * opt.min_ms / std::max(ms, 1e-3)));
            break;
        }
        inner *= 4;
    }
    std::vector<double> per_call;
    for (int r = 0; r < opt.reps; ++r) {
        auto t0 = Clock::now();
        for (int64_t i = 0; i < inner; ++i) fn();
        per_call.push_back(std::chrono::duration<double>(Clock::now() - t0).count() / double(inner));
    }
    return pick(opt, per_call);
}

// With --cpu-time: runs `work(t, nt)` on `threads` threads in one region and returns the CPU seconds of the
// slowest thread.
double slowest_thread_seconds(int threads, const std::function<void(int64_t, int64_t)>& work) {
    std::vector<double> secs(size_t(std::max(threads, 1)), 0.0);
#ifdef _OPENMP
#pragma omp parallel num_threads(threads)
    {
        const int64_t t = omp_get_thread_num(), nt = omp_get_num_threads();
        const double t0 = thread_seconds();
        work(t, nt);
        secs[size_t(t)] = thread_seconds() - t0;
    }
#else
    const double t0 = thread_seconds();
    work(0, 1);
    secs[0] = thread_seconds() - t0;
#endif
    return *std::max_element(secs.begin(), secs.end());
}

// ---- 1. FMA peak ----
// kAcc independent accumulators: enough to cover FMA latency x pipes with the widest vectors
// (e.g. 16 AVX-512 registers of 16 floats). acc = acc * m + a contracts to one FMA per element.
constexpr int kAcc = 256;

#if defined(__GNUC__)
__attribute__((noinline))
#endif
float fma_loop(int64_t iters, float m, float a) {
    float acc[kAcc];
    for (int l = 0; l < kAcc; ++l) acc[l] = float(l) * 1e-3f;
    for (int64_t i = 0; i < iters; ++i)
        for (int l = 0; l < kAcc; ++l) acc[l] = acc[l] * m + a;
    float s = 0;
    for (int l = 0; l < kAcc; ++l) s += acc[l];
    return s;
}

#if SPARSEPOSE_X86_KERNELS && defined(__GNUC__) && !defined(__clang__) && __GNUC__ >= 12
#define BENCH_GEMM_BF16 1
constexpr int kBf16Acc = 12;
__attribute__((noinline, target("avx512f,avx512bf16"))) float bf16_loop(int64_t iters) {
    __m512 acc[kBf16Acc];
    for (int l = 0; l < kBf16Acc; ++l) acc[l] = _mm512_set1_ps(float(l) * 1e-3f);
    const __m512bh a = (__m512bh)_mm512_set1_epi16(0x3f80), b = (__m512bh)_mm512_set1_epi16(0x3400);  // 1.0, ~1.2e-7
    for (int64_t i = 0; i < iters; ++i)
        for (int l = 0; l < kBf16Acc; ++l) acc[l] = _mm512_dpbf16_ps(acc[l], a, b);
    __m512 s = acc[0];
    for (int l = 1; l < kBf16Acc; ++l) s = _mm512_add_ps(s, acc[l]);
    return _mm512_reduce_add_ps(s);
}

// GFLOP/s of bf16_loop on `threads` threads at once (64 flops per vdpbf16ps).
double bf16_peak(const Options& opt, int threads) {
    const int64_t iters = 1 << 16;
    double sec = time_per_call(opt, [&] {
#ifdef _OPENMP
#pragma omp parallel num_threads(threads)
#endif
        {
            float s = bf16_loop(iters);
#ifdef _OPENMP
#pragma omp atomic
#endif
            g_sink += s;
        }
    });
#ifndef _OPENMP
    threads = 1;
#endif
    return 64.0 * kBf16Acc * double(iters) * threads / sec / 1e9;
}
#endif

// GFLOP/s of fma_loop on `threads` threads at once (each thread runs its own loop).
double fma_peak(const Options& opt, int threads) {
    volatile float vm = 0.9999999f, va = 1e-7f;
    const int64_t iters = 1 << 16;
    if (opt.cpu_time) {
        const double sec = self_timed_per_call(opt, [&] {
            return slowest_thread_seconds(threads, [&](int64_t, int64_t) { g_sink = g_sink + fma_loop(iters, vm, va); });
        });
#ifndef _OPENMP
        threads = 1;
#endif
        return 2.0 * kAcc * double(iters) * threads / sec / 1e9;
    }
    double sec = time_per_call(opt, [&] {
        float m = vm, a = va;
#ifdef _OPENMP
#pragma omp parallel num_threads(threads)
#endif
        {
            float s = fma_loop(iters, m, a);
#ifdef _OPENMP
#pragma omp atomic
#endif
            g_sink += s;
        }
    });
#ifndef _OPENMP
    threads = 1;
#endif
    return 2.0 * kAcc * double(iters) * threads / sec / 1e9;
}

// ---- 2. GEMM shapes ----
struct Shape3 {
    int64_t M, K, N;
    bool trans_a;  // A stored [K, M] (a weight gradient g^T x) instead of [M, K]
    bool trans_b;  // B stored [N, K] (the linear layer's weight layout) instead of [K, N]
    const char* what;
};

std::vector<float> random_vector(size_t n, sp::Rng& rng) {
    std::vector<float> v(n);
    for (auto& x : v) x = float(rng.uniform(-1, 1));
    return v;
}

struct GemmRow {
    Shape3 s;
    double gflops_1 = 0, gflops_2 = 0, eigen_1 = 0;
    double max_err = 0;
};

GemmRow bench_shape(const Options& opt, const Shape3& s) {
    sp::Rng rng(7);
    const int64_t M = s.M, K = s.K, N = s.N;
    std::vector<float> A = random_vector(size_t(M * K), rng), B = random_vector(size_t(K * N), rng);
    std::vector<float> C(size_t(M * N), 0.f), R(size_t(M * N), 0.f);
    const int64_t lda = s.trans_a ? M : K, ldb = s.trans_b ? K : N;
    const double flops = 2.0 * double(M) * double(N) * double(K);
    auto run = [&] {
        sp::gemm<float>(s.trans_a, s.trans_b, M, N, K, 1.f, A.data(), lda, B.data(), ldb, 0.f, C.data(), N);
    };

    GemmRow row;
    row.s = s;
    // Validate outside the timing: gemm (at 2 threads) against the reference loop.
    sp::set_num_threads(opt.threads);
    run();
    sp::gemm_ref<float>(s.trans_a, s.trans_b, M, N, K, 1.f, A.data(), lda, B.data(), ldb, 0.f, R.data(), N);
    for (size_t i = 0; i < C.size(); ++i)
        row.max_err = std::max(row.max_err, double(std::fabs(C[i] - R[i])) / (1.0 + std::fabs(double(R[i]))));

    sp::set_num_threads(1);
    row.gflops_1 = flops / time_per_call(opt, run) / 1e9;
    sp::set_num_threads(opt.threads);
    if (!opt.cpu_time) {
        row.gflops_2 = flops / time_per_call(opt, run) / 1e9;
    } else {
        // gemm's own driver (gemm.hpp): the same plan and panel ranges, a clock around each thread's panels.
        const auto plan = sp::detail::gemm_plan(M, N, K);
        const auto kernel = sp::detail::gemm_kernel(M, N, K);
        const int threads = int(std::min<int64_t>(sp::num_threads(), plan.panels));
        row.gflops_2 = flops /
                       self_timed_per_call(opt, [&] {
                           return slowest_thread_seconds(threads, [&](int64_t t, int64_t nt) {
                               sp::detail::gemm_panels(plan, plan.panels * t / nt, plan.panels * (t + 1) / nt, kernel,
                                                       s.trans_a, s.trans_b, M, N, K, 1.f, A.data(), lda, B.data(),
                                                       ldb, 0.f, C.data(), N);
                           });
                       }) /
                       1e9;
    }

    // Plain Eigen, one thread (what the engine would get without its own split).
    sp::set_num_threads(1);
    sp::MatrixMap<float> c(C.data(), M, N);
    auto eigen = [&](const auto& a) {
        if (!s.trans_b) {
            sp::ConstMatrixMap<float> b(B.data(), K, N);
            return flops / time_per_call(opt, [&] { c.noalias() = a * b; }) / 1e9;
        }
        sp::ConstMatrixMap<float> b(B.data(), N, K);
        return flops / time_per_call(opt, [&] { c.noalias() = a * b.transpose(); }) / 1e9;
    };
    row.eigen_1 = s.trans_a ? eigen(sp::ConstMatrixMap<float>(A.data(), K, M).transpose())
                            : eigen(sp::ConstMatrixMap<float>(A.data(), M, K));
    sp::set_num_threads(opt.threads);
    g_sink = g_sink + C[0];
    return row;
}

// ---- 3. pre-packed GEMM ----
struct PackedRow {
    double gflops_1 = 0, gflops_2 = 0, max_err = 0;
    int64_t stalls_2 = 0;  // stalls the worker pool saw during the multi-threaded timing
};

// A multi-threaded timing through the worker pool. After a stall (a worker that held a job up) the pool runs
// its next jobs on the caller alone (core/thread_pool.hpp), so one hiccup of a shared VM would silently turn
// the figure into a 1-thread one: each timing starts from a clean stall state and counts what it saw.
double time_per_call_pooled(const Options& opt, const std::function<void()>& fn, int64_t& stalls) {
    sp::WorkerPool& pool = sp::WorkerPool::instance();
    pool.reset_stall_state();
    const int64_t before = pool.stats().stalls;
    const double t = time_per_call(opt, fn);
    stalls += pool.stats().stalls - before;
    return t;
}
const char* stall_mark(int64_t stalls) { return stalls > 0 ? "*" : " "; }

// precision bf16: the weights packed in bfloat16 (validated against gemm_packed_bf16_ref).
PackedRow bench_packed(const Options& opt, int64_t M, int64_t K, int64_t N, sp::kernels::KernelPath path,
                       sp::kernels::Precision precision = sp::kernels::Precision::fp32) {
    namespace k = sp::kernels;
    sp::Rng rng(9);
    std::vector<float> A = random_vector(size_t(M * K), rng), W = random_vector(size_t(N * K), rng);
    std::vector<float> bias = random_vector(size_t(N), rng), C(size_t(M * N)), R(size_t(M * N));
    const k::PackedWeights P = k::pack_weights(W.data(), N, K, K, "weight", precision);
    const double flops = 2.0 * double(M) * double(N) * double(K);
    auto run = [&] { k::gemm_packed(M, A.data(), K, P, bias.data(), false, C.data(), N, path); };
    PackedRow row;
    run();
    if (precision == k::Precision::bf16)
        k::gemm_packed_bf16_ref(M, N, K, A.data(), K, W.data(), K, bias.data(), false, R.data(), N);
    else
        k::gemm_packed_ref(M, N, K, A.data(), K, W.data(), K, bias.data(), false, R.data(), N);
    for (size_t i = 0; i < C.size(); ++i)
        row.max_err = std::max(row.max_err, double(std::fabs(C[i] - R[i])) / (1.0 + std::fabs(double(R[i]))));
    sp::set_num_threads(1);
    row.gflops_1 = flops / time_per_call(opt, run) / 1e9;
    sp::set_num_threads(opt.threads);
    if (!opt.cpu_time || path == k::KernelPath::portable || precision == k::Precision::bf16) {
        row.gflops_2 = flops / time_per_call_pooled(opt, run, row.stalls_2) / 1e9;
    } else {
        // gemm_packed's own split: contiguous ranges of 64-column groups, a clock around each thread's range.
        const int64_t groups = (P.panel_count() + k::kGroupPanels - 1) / k::kGroupPanels;
        const int threads = int(std::min<int64_t>(opt.threads, groups));
        row.gflops_2 = flops /
                       self_timed_per_call(opt, [&] {
                           return slowest_thread_seconds(threads, [&](int64_t t, int64_t nt) {
                               k::detail::packed_groups(path, groups * t / nt, groups * (t + 1) / nt, M, A.data(), K, P,
                                                        bias.data(), false, C.data(), N);
                           });
                       }) /
                       1e9;
    }
    g_sink = g_sink + C[0];
    return row;
}

// ---- 4. pre-packed GEMM, the weights from memory ----
struct FromMemoryRow {
    double cached_1 = 0, memory_1 = 0, cached_2 = 0, memory_2 = 0;  // GFLOP/s
};

// gemm_packed of [M, K] by W^T on one packed copy of W (cache-resident after the first calls) and cycling
// over copies that fill 96 MB (each call's weight comes from memory), at 1 and opt.threads threads.
FromMemoryRow bench_packed_from_memory(const Options& opt, int64_t M, int64_t K, int64_t N,
                                       sp::kernels::Precision precision) {
    namespace k = sp::kernels;
    sp::Rng rng(10);
    std::vector<float> A = random_vector(size_t(M * K), rng), W = random_vector(size_t(N * K), rng);
    std::vector<float> bias = random_vector(size_t(N), rng), C(size_t(M * N));
    const double bytes = double(N * K) * (precision == k::Precision::bf16 ? 2.0 : 4.0);
    const size_t copies = size_t(std::max(2.0, std::ceil(96e6 / bytes)));
    std::vector<k::PackedWeights> P(copies);
    for (k::PackedWeights& p : P) k::pack_weights(W.data(), N, K, K, p, "weight", precision);
    const double flops = 2.0 * double(M) * double(N) * double(K);
    size_t next = 0;
    auto cached = [&] { k::gemm_packed(M, A.data(), K, P[0], bias.data(), false, C.data(), N); };
    auto memory = [&] {
        k::gemm_packed(M, A.data(), K, P[next], bias.data(), false, C.data(), N);
        next = next + 1 == copies ? 0 : next + 1;
    };
    FromMemoryRow row;
    sp::set_num_threads(1);
    row.cached_1 = flops / time_per_call(opt, cached) / 1e9;
    row.memory_1 = flops / time_per_call(opt, memory) / 1e9;
    sp::set_num_threads(opt.threads);
    row.cached_2 = flops / time_per_call(opt, cached) / 1e9;
    row.memory_2 = flops / time_per_call(opt, memory) / 1e9;
    g_sink = g_sink + C[0];
    return row;
}

// ---- 5. per-op overhead through the tape ----
double tape_overhead_ns(const Options& opt, bool record) {
    auto x = sp::Var<float>::leaf(sp::Tensor<float>::full(sp::Shape{4}, 1.f), true);
    auto y = sp::Var<float>::leaf(sp::Tensor<float>::full(sp::Shape{4}, 2.f), true);
    constexpr int kOps = 256;  // ops per call; the tape is cleared after each batch (included in the time)
    double sec = time_per_call(opt, [&] {
        if (record) {
            for (int i = 0; i < kOps; ++i) {
                auto z = sp::add(x, y);
                g_sink = g_sink + z.value()[0];
            }
            sp::Tape<float>::active().clear();
        } else {
            sp::NoGradGuard guard;
            for (int i = 0; i < kOps; ++i) {
                auto z = sp::add(x, y);
                g_sink = g_sink + z.value()[0];
            }
        }
    });
    return sec / kOps * 1e9;
}

[[noreturn]] void usage(int code) {
    std::printf(
        "usage: bench_gemm [--reps N] [--min-ms MS] [--shape MxKxN] [--threads T] [--best] [--cpu-time]\n"
        "  float32 FMA peak, GEMM GFLOP/s of the models' shapes at 1 and T (default 2) threads with their\n"
        "  share of the peak, plain single-thread Eigen for reference, and the tape's per-op overhead.\n"
        "  Figures are medians of --reps repetitions (default 11) of >= --min-ms ms (default 30) each;\n"
        "  --best reports the fastest repetition instead (an estimate of the speed on an idle machine).\n"
        "  --cpu-time times each thread's own work by its CPU clock (time descheduled by other jobs and\n"
        "  fork/join are left out), to estimate the speed on an idle machine while other jobs run.\n");
    std::exit(code);
}

}  // namespace

int main(int argc, char** argv) {
    Options opt;
    for (int i = 1; i < argc; ++i) {
        std::string a = argv[i];
        auto value = [&]() -> std::string {
            if (i + 1 >= argc) usage(2);
            return argv[++i];
        };
        if (a == "--help" || a == "-h") usage(0);
        else if (a == "--reps") opt.reps = std::max(1, std::atoi(value().c_str()));
        else if (a == "--min-ms") opt.min_ms = std::max(1.0, std::atof(value().c_str()));
        else if (a == "--shape") opt.shape = value();
        else if (a == "--threads") opt.threads = std::max(1, std::atoi(value().c_str()));
        else if (a == "--best") opt.best = true;
        else if (a == "--cpu-time") opt.cpu_time = true;
        else {
            std::fprintf(stderr, "bench_gemm: unknown argument '%s'\n", a.c_str());
            usage(2);
        }
    }

    // The shapes of issue 2 as (M x K)(K x N) with both operands plain, then the same products in the
    // layouts the layers really call: linear forward x W^T (B transposed) and a weight gradient g^T x.
    std::vector<Shape3> shapes = {
        {61, 512, 512, false, false, "per-frame"},   {61, 512, 1024, false, false, "per-frame"},
        {64, 118, 512, false, false, "per-frame"},   {1952, 512, 1024, false, false, "training"},
        {512, 512, 2048, false, false, "training"},  {61, 512, 512, false, true, "linear fwd"},
        {61, 512, 1024, false, true, "linear fwd"},  {64, 118, 512, false, true, "linear fwd"},
        {1952, 512, 1024, false, true, "linear fwd"}, {1024, 1952, 512, true, false, "weight grad"},
    };
    if (!opt.shape.empty()) {
        Shape3 s{0, 0, 0, false, false, "custom"};
        if (std::sscanf(opt.shape.c_str(), "%ldx%ldx%ld", &s.M, &s.K, &s.N) != 3 || s.M <= 0 || s.K <= 0 || s.N <= 0) {
            std::fprintf(stderr, "bench_gemm: --shape wants MxKxN with positive sizes, got '%s'\n", opt.shape.c_str());
            return 2;
        }
        shapes = {s, Shape3{s.M, s.K, s.N, false, true, "custom"}, Shape3{s.M, s.K, s.N, true, false, "custom"}};
    }

    std::printf("sparsepose %s bench_gemm: Eigen %d.%d.%d, OpenMP %s, %d-thread column, %s of %d reps, %s\n",
                sp::version_string(), EIGEN_WORLD_VERSION, EIGEN_MAJOR_VERSION, EIGEN_MINOR_VERSION,
                sp::openmp_enabled() ? "on" : "off", opt.threads, opt.best ? "BEST" : "median", opt.reps,
                opt.cpu_time ? "per-thread CPU time (slowest thread)" : "wall-clock");
    std::printf("ISA: %s\n", Eigen::SimdInstructionSetsInUse());

    const double peak1 = fma_peak(opt, 1);
    const double peak2 = fma_peak(opt, opt.threads);
    std::printf("\nfloat32 FMA peak: %.1f GFLOP/s on 1 thread, %.1f GFLOP/s on %d threads\n", peak1, peak2,
                opt.threads);
    double bf16_peak1 = 0, bf16_peak2 = 0;
#ifdef BENCH_GEMM_BF16
    if (sp::kernels::cpu_features().avx512_bf16) {
        const double b1 = bf16_peak(opt, 1), b2 = bf16_peak(opt, opt.threads);
        bf16_peak1 = b1;
        bf16_peak2 = b2;
        std::printf("bf16 dot-product peak (vdpbf16ps): %.1f GFLOP/s on 1 thread (%.2fx FMA), %.1f GFLOP/s on %d threads "
                    "(%.2fx)\n",
                    b1, b1 / peak1, b2, opt.threads, b2 / peak2);
    } else {
        std::printf("bf16 dot-product peak: this CPU has no AVX512_BF16\n");
    }
#endif
    std::printf("\n");

    std::printf("%-24s %-11s %9s %7s %9s %7s %9s %7s  %s\n", "shape (MxK)(KxN)", "use", "1 thread", "%peak", "2 threads",
                "%peak", "Eigen 1t", "ratio", "max rel err");
    bool ok = true;
    for (const auto& s : shapes) {
        GemmRow r = bench_shape(opt, s);
        char name[64];
        if (s.trans_a)
            std::snprintf(name, sizeof name, "(%ldx%ld)^T(%ldx%ld)", long(s.K), long(s.M), long(s.K), long(s.N));
        else
            std::snprintf(name, sizeof name, "(%ldx%ld)(%ldx%ld)%s", long(s.M), long(s.K), s.trans_b ? long(s.N) : long(s.K),
                          s.trans_b ? long(s.K) : long(s.N), s.trans_b ? "^T" : "");
        std::printf("%-24s %-11s %9.1f %6.1f%% %9.1f %6.1f%% %9.1f %6.2fx  %.1e\n", name, s.what, r.gflops_1,
                    100 * r.gflops_1 / peak1, r.gflops_2, 100 * r.gflops_2 / peak2, r.eigen_1, r.gflops_2 / r.eigen_1,
                    r.max_err);
        if (!(r.max_err < 1e-4)) ok = false;
    }
    std::printf("(GFLOP/s = 2*M*N*K / time; %%peak against the 1-thread and %d-thread FMA peak above; ratio = gemm at %d "
                "threads / Eigen at 1; (x)(W)^T = B stored [N, K] as a linear weight; (g)^T(x) = A stored [K, M])\n\n",
                opt.threads, opt.threads);

    // Pre-packed GEMM: the per-frame products of configs/paper.json (61 tokens, d_model 512, feed-forward
    // 1024, q | k | v 1536; the LSTM's input product 60 x 128 -> 512) and training batches.
    struct PackedShape {
        int64_t M, K, N;
        const char* what;
    };
    std::vector<PackedShape> packed = {
        {61, 512, 1536, "qkv (paper)"}, {61, 512, 512, "out_proj"}, {61, 512, 1024, "linear1"},
        {61, 1024, 512, "linear2"},     {61, 512, 2048, "N=2048"},   {60, 128, 512, "lstm W_ih"},
        {1, 512, 1024, "1 row"},        {1952, 512, 1024, "training"}, {640, 512, 512, "training"},
    };
    if (!opt.shape.empty()) packed = {PackedShape{shapes[0].M, shapes[0].K, shapes[0].N, "custom"}};
    std::printf("pre-packed GEMM, C = A W^T + b (kernels::gemm_packed; W [N, K] packed once)\n");
    std::printf("%-18s %-12s %-9s %9s %7s %9s %7s  %s\n", "shape MxKxN", "use", "path", "1 thread", "%peak", "2 threads",
                "%peak", "max rel err");
    int stalled_rows = 0;
    for (const auto& s : packed)
        for (sp::kernels::KernelPath path :
             {sp::kernels::KernelPath::avx512, sp::kernels::KernelPath::avx2, sp::kernels::KernelPath::portable}) {
            if (!sp::kernels::cpu_supports(path)) continue;
            const PackedRow r = bench_packed(opt, s.M, s.K, s.N, path);
            char name[64];
            std::snprintf(name, sizeof name, "%ldx%ldx%ld", long(s.M), long(s.K), long(s.N));
            std::printf("%-18s %-12s %-9s %9.1f %6.1f%% %9.1f %6.1f%%%s %.1e\n", name, s.what,
                        sp::kernels::kernel_path_name(path), r.gflops_1, 100 * r.gflops_1 / peak1, r.gflops_2,
                        100 * r.gflops_2 / peak2, stall_mark(r.stalls_2), r.max_err);
            stalled_rows += r.stalls_2 > 0;
            if (!(r.max_err < 1e-4)) ok = false;
        }
    if (sp::kernels::cpu_supports_bf16() && bf16_peak1 > 0) {
        std::printf("\nthe same with the weights in bf16 (vdpbf16ps, float32 sums; %%peak against the bf16 peak above; "
                    "error against gemm_packed_bf16_ref)\n");
        for (const auto& s : packed) {
            const PackedRow r = bench_packed(opt, s.M, s.K, s.N, sp::kernels::KernelPath::avx512, sp::kernels::Precision::bf16);
            char name[64];
            std::snprintf(name, sizeof name, "%ldx%ldx%ld", long(s.M), long(s.K), long(s.N));
            std::printf("%-18s %-12s %-9s %9.1f %6.1f%% %9.1f %6.1f%%%s %.1e\n", name, s.what, "bf16", r.gflops_1,
                        100 * r.gflops_1 / bf16_peak1, r.gflops_2, 100 * r.gflops_2 / bf16_peak2, stall_mark(r.stalls_2),
                        r.max_err);
            stalled_rows += r.stalls_2 > 0;
            if (!(r.max_err < 1e-4)) ok = false;
        }
    }
    if (stalled_rows > 0)
        std::printf("* the worker pool saw stalls during this 2-thread timing (a worker descheduled while it held a job), "
                    "so part of it ran on one thread: not the product's speed; run again on a quieter machine\n");
    std::printf("\n");

    if (opt.shape.empty() && sp::kernels::cpu_supports(sp::kernels::KernelPath::avx512) && !opt.cpu_time) {
        std::printf("the per-frame products with the weights from memory (each call the next of copies filling 96 MB) "
                    "against one cache-resident copy, GFLOP/s\n");
        std::printf("%-18s %-12s %-6s %9s %9s %6s %9s %9s %6s\n", "shape MxKxN", "use", "weight", "cached 1t", "memory 1t",
                    "ratio", "cached 2t", "memory 2t", "ratio");
        for (sp::kernels::Precision precision : {sp::kernels::Precision::fp32, sp::kernels::Precision::bf16}) {
            if (precision == sp::kernels::Precision::bf16 && !sp::kernels::cpu_supports_bf16()) continue;
            for (size_t i = 0; i < 4; ++i) {  // qkv, out_proj, linear1, linear2
                const PackedShape& s = packed[i];
                const FromMemoryRow r = bench_packed_from_memory(opt, s.M, s.K, s.N, precision);
                char name[64];
                std::snprintf(name, sizeof name, "%ldx%ldx%ld", long(s.M), long(s.K), long(s.N));
                std::printf("%-18s %-12s %-6s %9.1f %9.1f %5.2fx %9.1f %9.1f %5.2fx\n", name, s.what,
                            sp::kernels::precision_name(precision), r.cached_1, r.memory_1, r.memory_1 / r.cached_1,
                            r.cached_2, r.memory_2, r.memory_2 / r.cached_2);
            }
        }
        std::printf("\n");
    }

    sp::set_num_threads(1);
    std::printf("tape overhead, add of two [4] tensors: %.0f ns/op recording, %.0f ns/op under NoGradGuard\n",
                tape_overhead_ns(opt, true), tape_overhead_ns(opt, false));
    if (!ok) {
        std::printf("FAILED: gemm disagrees with gemm_ref (or gemm_packed with gemm_packed_ref)\n");
        return 1;
    }
    return 0;
}

SPARSEPOSE_BENCH_END(gemm)
