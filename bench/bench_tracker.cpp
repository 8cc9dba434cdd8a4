// bench_tracker: per-frame latency of the streaming pipeline (runtime/pipeline.hpp) at steady state,
// random weights (timing does not depend on the values), float32, batch 1 (issue 6 "Targets").
//
// For each config and thread count: warm-up past a full window, then --frames steps of
// StreamingPipeline::step() timed one by one (p50, p90, mean wall ms; CPU ms per frame), the heap
// allocations counted over those steps (a counting operator new in this program), and the naive
// reference (ReferencePipeline: the models' own infer() on each padded window) over --ref-frames steps
// of the same stream, with the speed-ups p50(reference) / p50(pipeline) and cpu(reference) / cpu(pipeline)
// (CPU ms per frame: process CPU time, all threads; on a busy shared machine the steadier figure) and the
// largest output difference.
//
// Usage: bench_tracker [--config FILE]... [--frames 3000] [--threads N]... [--ref-frames 100]
//                      [--no-reference] [--tracker] [--contend] [--kernel avx512|avx2|portable]
//   --contend runs a busy loop on a thread pinned to the LAST CPU of this process's affinity mask for the
//   whole measurement (the load a game engine or a VR runtime puts on "the other core"), so everyone
//   measures under the same load; compare the 1- and 2-thread rows of one --contend run. After a row that
//   used the worker pool a line says how many jobs it ran, how many stalls it saw and how many jobs ran on
//   the caller alone because of them (core/thread_pool.hpp).
//   --streams N adds a row "<config>xN": StreamingPipeline with N streams per step (one server, N users);
//   its times are per STEP (N frames), and "per stream" = p50 / N is printed after it.
//   --kernel forces the GEMM kernel path (as SPARSEPOSE_KERNEL; core/kernels/cpu.hpp).
//   --precision fp32|bf16 (repeatable; default fp32): the weights' format (runtime/pipeline.hpp); a bf16 row
//   is named "<config>/bf16", and its max|diff| column is its difference from the float32 reference.
//   --tracker adds a row "<config>+trk": runtime::Tracker::push + reading the pose per 30 fps frame (the
//   integrator's whole call; run_tracker below).
//   defaults: configs/paper.json and configs/small.json, 1 and 2 threads.
// Under callgrind (instructions per frame, repeatable on a noisy machine): run with --no-reference at two
// frame counts and divide the difference, e.g. --frames 100 and --frames 200 (bench/README.md).
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <memory>
#include <new>
#include <thread>
#if defined(__linux__)
#include <pthread.h>
#include <sched.h>
#endif
#include <string>
#include <vector>

#include <sparsepose/core/kernels/cpu.hpp>
#include <sparsepose/core/parallel.hpp>
#include <sparsepose/core/thread_pool.hpp>
#include <sparsepose/model/config.hpp>
#include <sparsepose/runtime/pipeline.hpp>
#include <sparsepose/runtime/reference_pipeline.hpp>
#include <sparsepose/runtime/tracker.hpp>

#include "bench_registry.hpp"

namespace {
std::atomic<bool> g_counting{false};
std::atomic<long> g_news{0};
}  // namespace

namespace {
void* counted_alloc(std::size_t n) {
    if (g_counting.load(std::memory_order_relaxed)) g_news.fetch_add(1, std::memory_order_relaxed);
    void* p = std::malloc(n == 0 ? 1 : n);
    if (!p) throw std::bad_alloc();
    return p;
}
}  // namespace

void* operator new(std::size_t n) { return counted_alloc(n); }
void* operator new[](std::size_t n) { return counted_alloc(n); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }

SPARSEPOSE_BENCH_BEGIN(tracker)
using namespace sparsepose;

namespace {

double cpu_ms() {
    timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

// A smooth synthetic stream of raw sparse signals [n, 54] (timing does not depend on the values).
std::vector<float> stream(int64_t n) {
    std::vector<float> x(static_cast<size_t>(n * 54));
    for (int64_t t = 0; t < n; ++t)
        for (int k = 0; k < 54; ++k)
            x[static_cast<size_t>(t * 54 + k)] = static_cast<float>(std::sin(0.013 * double(t) * (k % 7 + 1)) + 0.1 * k);
    return x;
}

struct Stats {
    double p50 = 0, p90 = 0, mean = 0, cpu = 0;
    long allocations = 0;
};

// Per-frame wall times (ms, any order) and the CPU time of the loop -> the statistics; reads the allocation
// counter of the loop.
Stats summarize(std::vector<double> ms, double cpu_total_ms) {
    Stats s;
    s.allocations = g_news.load();
    const double frames = double(ms.size());
    s.cpu = cpu_total_ms / frames;
    for (double v : ms) s.mean += v / frames;
    std::sort(ms.begin(), ms.end());
    s.p50 = ms[ms.size() / 2];
    s.p90 = ms[std::min(ms.size() - 1, ms.size() * 9 / 10)];
    return s;
}

template <class P>
Stats run(P& p, const std::vector<float>& x, int64_t warm, int64_t frames, std::vector<float>* outputs) {
    for (int64_t t = 0; t < warm; ++t) p.step(x.data() + t * 54);
    std::vector<double> ms(static_cast<size_t>(frames));
    g_news = 0;
    g_counting = true;
    const double c0 = cpu_ms();
    for (int64_t i = 0; i < frames; ++i) {
        const auto t0 = std::chrono::steady_clock::now();
        const float* y = p.step(x.data() + (warm + i) * 54);
        ms[static_cast<size_t>(i)] = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
        if (outputs) outputs->insert(outputs->end(), y, y + 132);
    }
    const double c1 = cpu_ms();
    g_counting = false;
    Stats s = summarize(ms, c1 - c0);
    return s;
}

// --streams: N streams per step; stream n reads the synthetic stream shifted by 7 n frames.
Stats run_streams(runtime::StreamingPipeline& p, const std::vector<float>& x, int64_t warm, int64_t frames) {
    const int64_t N = p.streams();
    std::vector<float> in(static_cast<size_t>(N * 54));
    auto fill = [&](int64_t t) {
        for (int64_t n = 0; n < N; ++n) std::copy(x.data() + (t + 7 * n) * 54, x.data() + (t + 7 * n + 1) * 54, in.data() + n * 54);
    };
    for (int64_t t = 0; t < warm; ++t) {
        fill(t);
        p.step(in.data());
    }
    std::vector<double> ms(static_cast<size_t>(frames));
    g_news = 0;
    g_counting = true;
    const double c0 = cpu_ms();
    for (int64_t i = 0; i < frames; ++i) {
        fill(warm + i);
        const auto t0 = std::chrono::steady_clock::now();
        p.step(in.data());
        ms[static_cast<size_t>(i)] = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    }
    const double c1 = cpu_ms();
    g_counting = false;
    return summarize(ms, c1 - c0);
}

// --tracker: the whole per-frame call of an integrator, runtime::Tracker::push + reading the pose (device
// validation, resampling, X_t, the pipeline, Gram-Schmidt, FK, frame map), one push per 30 fps frame of a
// smooth synthetic headset / controller stream (OpenXR frame, VR offset estimates).
Stats run_tracker(runtime::Tracker& tr, int64_t warm, int64_t frames) {
    auto pose = [](double t, int k) {
        const double yaw = 0.5 * std::sin(0.4 * t) + 0.2 * k, q[4] = {0, std::sin(0.5 * yaw), 0, std::cos(0.5 * yaw)};
        const double p[3] = {0.25 * (k == 2) - 0.25 * (k == 1) + 0.1 * std::sin(t), k == 0 ? 1.6 : 1.1 + 0.1 * std::sin(2 * t + k),
                             k == 0 ? 0.0 : -0.3 + 0.1 * std::cos(3 * t)};
        return runtime::DevicePose::from_quaternion(p, q);
    };
    double sink = 0;
    for (int64_t i = 0; i < warm; ++i) tr.push(double(i) / 30, pose(double(i) / 30, 0), pose(double(i) / 30, 1), pose(double(i) / 30, 2));
    std::vector<double> ms(static_cast<size_t>(frames));
    g_news = 0;
    g_counting = true;
    const double c0 = cpu_ms();
    for (int64_t i = warm; i < warm + frames; ++i) {
        const double t = double(i) / 30;
        const runtime::DevicePose h = pose(t, 0), l = pose(t, 1), r = pose(t, 2);
        const auto t0 = std::chrono::steady_clock::now();
        const runtime::BodyPose& b = tr.push(t, h, l, r);
        sink += b.global_positions[10][1] + b.local_quaternions[3][0];  // read the pose
        ms[static_cast<size_t>(i - warm)] = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    }
    const double c1 = cpu_ms();
    g_counting = false;
    Stats s = summarize(ms, c1 - c0);
    if (!std::isfinite(sink)) s.allocations = -1;
    return s;
}

// --contend: a busy loop pinned to one CPU until stopped.
class BusyLoop {
public:
    BusyLoop() {
#if defined(__linux__)
        cpu_set_t mask;
        CPU_ZERO(&mask);
        if (sched_getaffinity(0, sizeof mask, &mask) == 0)
            for (int c = 0; c < CPU_SETSIZE; ++c)
                if (CPU_ISSET(c, &mask)) cpu_ = c;
#endif
        thread_ = std::thread([this] {
#if defined(__linux__)
            cpu_set_t one;
            CPU_ZERO(&one);
            CPU_SET(cpu_, &one);
            pinned_ = pthread_setaffinity_np(pthread_self(), sizeof one, &one) == 0;
#endif
            ready_ = true;
            volatile double x = 1.0;
            while (!stop_.load(std::memory_order_relaxed)) x = x * 1.0000001 + 1e-9;
        });
        while (!ready_.load()) std::this_thread::yield();
    }
    ~BusyLoop() {
        stop_ = true;
        thread_.join();
    }
    int cpu() const { return cpu_; }
    bool pinned() const { return pinned_; }

private:
    int cpu_ = 0;
    std::atomic<bool> stop_{false};
    std::atomic<bool> pinned_{false}, ready_{false};
    std::thread thread_;
};

int usage(const char* msg) {
    std::fprintf(stderr, "bench_tracker: %s\nusage: bench_tracker [--config FILE]... [--frames N] [--threads N]... "
                         "[--ref-frames N] [--no-reference] [--tracker] [--contend] [--streams N] [--kernel avx512|avx2|portable]\n"
                         "       [--precision fp32|bf16]...\n", msg);
    return 2;
}

}  // namespace

int main(int argc, char** argv) {
    std::vector<std::string> configs;
    std::vector<int> threads;
    int64_t frames = 3000, ref_frames = 100;
    bool reference = true, tracker = false, contend = false;
    int64_t streams = 1;
    std::string kernel;
    std::vector<std::string> precision_names;
    for (int i = 1; i < argc; ++i) {
        const std::string a = argv[i];
        auto value = [&]() -> std::string {
            if (i + 1 >= argc) {
                std::fprintf(stderr, "bench_tracker: %s needs a value\n", a.c_str());
                std::exit(2);
            }
            return argv[++i];
        };
        if (a == "--config") configs.push_back(value());
        else if (a == "--frames") frames = std::atoll(value().c_str());
        else if (a == "--threads") threads.push_back(std::atoi(value().c_str()));
        else if (a == "--ref-frames") ref_frames = std::atoll(value().c_str());
        else if (a == "--no-reference") reference = false;
        else if (a == "--tracker") tracker = true;
        else if (a == "--contend") contend = true;
        else if (a == "--streams") streams = std::atoll(value().c_str());
        else if (a == "--kernel") kernel = value();
        else if (a == "--precision") precision_names.push_back(value());
        else return usage(("unknown option " + a).c_str());
    }
    if (frames < 1) return usage("--frames must be >= 1");
    if (ref_frames < 1) return usage("--ref-frames must be >= 1");
    if (streams < 1) return usage("--streams must be >= 1");
    for (int t : threads)
        if (t < 1) return usage("--threads must be >= 1");
    if (configs.empty()) configs = {SPARSEPOSE_SOURCE_DIR "/configs/paper.json", SPARSEPOSE_SOURCE_DIR "/configs/small.json"};
    if (threads.empty()) threads = {1, 2};
    try {
        if (!kernel.empty()) kernels::set_kernel_path(kernels::parse_kernel_path(kernel, "--kernel"));
        if (precision_names.empty()) precision_names = {"fp32"};
        std::vector<kernels::Precision> precisions;
        for (const std::string& n : precision_names) {
            precisions.push_back(kernels::parse_precision(n, "--precision"));
            if (precisions.back() == kernels::Precision::bf16) kernels::require_bf16(kernels::kernel_path(), "--precision bf16");
        }
        std::unique_ptr<BusyLoop> busy;
        if (contend) busy = std::make_unique<BusyLoop>();
        std::printf("kernel path %s; %s\n", kernels::kernel_path_name(kernels::kernel_path()),
                    busy ? ("--contend: a busy loop pinned to CPU " + std::to_string(busy->cpu()) +
                            (busy->pinned() ? "" : " (pinning FAILED: unpinned)")).c_str()
                         : "no added load");
        std::printf("%-8s %3s %7s %9s %9s %9s %9s %6s | %9s %9s %8s %8s %10s\n", "config", "thr", "frames", "p50 ms", "p90 ms",
                    "mean ms", "cpu ms", "allocs", "ref p50", "ref cpu", "x p50", "x cpu", "max|diff|");
        for (const std::string& path : configs) {
            const model::Config cfg = model::read_config(path);
            model::SequenceModel<float> seq(cfg);
            std::unique_ptr<model::SparseMotionEncoder<float>> sparse;
            if (cfg.model.sequence.motion_embedding) sparse = std::make_unique<model::SparseMotionEncoder<float>>(cfg);
            const runtime::ModelBundle bundle = runtime::borrow_model_bundle(seq, cfg, sparse.get(), sparse ? &cfg : nullptr);
            const int64_t warm = std::max<int64_t>(cfg.window, 1) + 10;
            const std::vector<float> x = stream(warm + std::max(frames, ref_frames) + 7 * streams);
            for (int nt : threads)
            for (const kernels::Precision prec : precisions) {
                set_num_threads(nt);
                const std::string name =
                    cfg.name + (prec == kernels::Precision::bf16 ? "/bf16" : "");
                runtime::StreamingPipeline p(bundle, 1, prec);
                const WorkerPool::Stats pool0 = WorkerPool::instance().stats();
                const Stats s = run(p, x, warm, frames, nullptr);
                const WorkerPool::Stats pool1 = WorkerPool::instance().stats();
                std::printf("%-8s %3d %7lld %9.3f %9.3f %9.3f %9.3f %6ld |", name.c_str(), nt, static_cast<long long>(frames),
                            s.p50, s.p90, s.mean, s.cpu, s.allocations);
                if (reference) {
                    runtime::ReferencePipeline ref(bundle);
                    runtime::StreamingPipeline p2(bundle, 1, prec);
                    std::vector<float> yr, yf;
                    const Stats r = run(ref, x, warm, ref_frames, &yr);
                    run(p2, x, warm, ref_frames, &yf);
                    double worst = 0;
                    for (size_t i = 0; i < yr.size(); ++i) worst = std::max(worst, std::fabs(double(yr[i]) - double(yf[i])));
                    std::printf(" %9.3f %9.3f %7.2fx %7.2fx %10.2e\n", r.p50, r.cpu, r.p50 / s.p50, r.cpu / s.cpu, worst);
                } else {
                    std::printf(" %9s %9s %8s %8s %10s\n", "-", "-", "-", "-", "-");
                }
                if (pool1.jobs > pool0.jobs)  // the stall rule of core/thread_pool.hpp during this row
                    std::printf("%-12s worker pool: %lld jobs, %lld stalls, %lld jobs run on the caller alone\n", "",
                                static_cast<long long>(pool1.jobs - pool0.jobs),
                                static_cast<long long>(pool1.stalls - pool0.stalls),
                                static_cast<long long>(pool1.solo_jobs - pool0.solo_jobs));
                if (streams > 1) {
                    runtime::StreamingPipeline ps(bundle, streams, prec);
                    const Stats m = run_streams(ps, x, warm, frames);
                    std::printf("%-8s %3d %7lld %9.3f %9.3f %9.3f %9.3f %6ld | per stream: p50 %.3f ms = %.2fx the 1-stream p50\n",
                                (name + "x" + std::to_string(streams)).c_str(), nt, static_cast<long long>(frames), m.p50,
                                m.p90, m.mean, m.cpu, m.allocations, m.p50 / double(streams),
                                m.p50 / double(streams) / s.p50);
                }
                if (tracker) {
                    runtime::TrackerOptions o;
                    o.frame = runtime::Frame::openxr;
                    o.offsets = runtime::DeviceOffsets::vr_estimates();
                    o.precision = prec;
                    runtime::Tracker tr(bundle, o);
                    const Stats t = run_tracker(tr, warm, frames);
                    std::printf("%-8s %3d %7lld %9.3f %9.3f %9.3f %9.3f %6ld | %9s %9s %8s %8s %10s  (Tracker push + read)\n",
                                (name + "+trk").c_str(), nt, static_cast<long long>(frames), t.p50, t.p90, t.mean, t.cpu,
                                t.allocations, "-", "-", "-", "-", "-");
                }
                std::fflush(stdout);
            }
        }
    } catch (const std::exception& e) {
        std::fprintf(stderr, "bench_tracker: %s\n", e.what());
        return 2;
    }
    return 0;
}

SPARSEPOSE_BENCH_END(tracker)
