// runtime/pipeline.hpp allocates nothing in its steady state. The counting harness is tests/alloc_counter.hpp
// (a replacement global operator new / delete, and EIGEN_RUNTIME_NO_MALLOC: Eigen's own heap allocations,
// e.g. GEMM packing buffers above its stack limit, then check is_malloc_allowed and fail the test).
// After a warm-up (the first frames, OpenMP's thread team), 200 steps must make zero allocations, at 1 and
// 2 threads, for a model small enough for the sanitizer build and for one whose products are large enough
// for gemm to cut them into panels (M*N*K >= 2^19: 21 x 384 x 128) and run them on 2 threads.
// Expected value: 0 allocations (the contract); the counter itself is checked to work (a std::vector).
#include "alloc_counter.hpp"

#include <doctest/doctest.h>

#include <cmath>
#include <sparsepose/core/kernels/attention.hpp>
#include <sparsepose/core/parallel.hpp>
#include <sparsepose/core/thread_pool.hpp>
#include <sparsepose/runtime/pipeline.hpp>
#include <string>
#include <thread>
#include <vector>

using namespace sparsepose;

namespace {

model::Config config(int64_t d, int64_t ff, int64_t hidden, int64_t window) {
    nlohmann::json j = nlohmann::json::parse(R"({
      "format": "sparsepose-config", "version": 1, "name": "na", "seed": 2, "window": 60,
      "model": {"prior": {"d_model": 32, "layers": 2, "heads": 4, "feedforward": 64},
                "sparse": {"d_model": 32, "layers": 2, "heads": 4, "feedforward": 64},
                "embedding_dim": 16, "sequence": {"hidden": 32, "layers": 2}}})");
    for (const char* k : {"prior", "sparse"}) {
        j["model"][k]["d_model"] = d;
        j["model"][k]["feedforward"] = ff;
    }
    j["model"]["sequence"]["hidden"] = hidden;
    j["window"] = window;
    return model::parse_config(j, "no-alloc-test");
}

struct Counts {
    long news = 0, eigen = 0;
    double checksum = 0;
    std::string first;  // the first failed Eigen assertion
};

Counts steady_state_allocations(const model::Config& cfg, int threads,
                                kernels::Precision precision = kernels::Precision::fp32) {
    set_num_threads(threads);
    model::SequenceModel<float> seq(cfg);
    model::SparseMotionEncoder<float> sparse(cfg);
    runtime::StreamingPipeline p(runtime::borrow_model_bundle(seq, cfg, &sparse, &cfg), 1, precision);
    std::vector<float> x(54);
    auto frame = [&](int64_t t) {
        for (int k = 0; k < 54; ++k) x[static_cast<size_t>(k)] = static_cast<float>(std::sin(0.01 * double(t * (k + 1))));
    };
    const int64_t warm = cfg.window + 10;
    for (int64_t t = 0; t < warm; ++t) {  // warm-up: past a full window, threads started
        frame(t);
        p.step(x.data());
    }
    Counts c;
    AllocationWindow window;
    for (int64_t t = warm; t < warm + 200; ++t) {
        frame(t);
        const float* y = p.step(x.data());
        c.checksum += static_cast<double>(y[0]);
    }
    window.stop();
    c.news = g_news.load();
    c.eigen = g_eigen_violations.load();
    c.first = g_eigen_first;
    return c;
}

}  // namespace

TEST_CASE("no-alloc: the counters see allocations") {
    g_news = 0;
    g_counting = true;
    std::vector<int>* v = new std::vector<int>(100);
    g_counting = false;
    CHECK(g_news.load() >= 2);
    delete v;
    g_eigen_violations = 0;
    Eigen::internal::set_is_malloc_allowed(false);
    Eigen::VectorXf big(1000);  // a heap allocation Eigen must report
    Eigen::internal::set_is_malloc_allowed(true);
    CHECK(g_eigen_violations.load() >= 1);
    big.setZero();
    CHECK(big.sum() == 0.0f);
}

TEST_CASE("no-alloc: attention_head with its workspace allocates nothing on a thread that never ran it") {
    // A new thread has empty thread-local buffers: sparsepose::gemm's microkernel path would grow its own
    // on the first product there. With the caller's workspace it must not. Expected: 0 allocations with the
    // workspace; without it (AVX-512 path only, where gemm packs into that buffer) at least one, which shows
    // this test can see the difference.
    const int64_t L = 61, dh = 64, ld = 3 * dh;
    std::vector<float> qkv(static_cast<size_t>(L * ld)), out(static_cast<size_t>(L * dh)), P(static_cast<size_t>(L * L));
    for (size_t i = 0; i < qkv.size(); ++i) qkv[i] = float(std::sin(0.37 * double(i)));
    std::vector<float> workspace(static_cast<size_t>(kernels::attention_workspace_floats(L, L, dh)));
    long with = -1, without = -1;
    std::thread([&] {
        {
            AllocationWindow w;
            kernels::attention_head(L, L, dh, 0.125f, qkv.data(), ld, qkv.data() + dh, ld, qkv.data() + 2 * dh, ld,
                                    out.data(), dh, P.data(), workspace.data());
            w.stop();
            with = g_news.load() + g_eigen_violations.load();
        }
        AllocationWindow w;
        kernels::attention_head(L, L, dh, 0.125f, qkv.data(), ld, qkv.data() + dh, ld, qkv.data() + 2 * dh, ld,
                                out.data(), dh, P.data());
        w.stop();
        without = g_news.load() + g_eigen_violations.load();
    }).join();
    CHECK(with == 0);
    if (kernels::kernel_path() == kernels::KernelPath::avx512) CHECK(without > 0);
}

TEST_CASE("no-alloc: a second thread that joins in mid-stream allocates nothing (its first attention included)") {
    // The pipeline is built and run at 1 thread, so no pool thread has run its attention; then 2 threads.
    // The pool's worker is started first (a job without attention), so only the pipeline's own work counts.
    // Both attention layouts: one scratch slot per (stream, head) (d_model 32, heads of 8) and one per head,
    // each head's product and attention in one chunk (d_model 256, heads of 64). Expected: 0 allocations.
    const int saved = num_threads();
    for (const model::Config& cfg : {config(32, 64, 32, 60), config(256, 256, 32, 12)}) {
        CAPTURE(cfg.model.sparse.d_model);
        set_num_threads(1);
        model::SequenceModel<float> seq(cfg);
        model::SparseMotionEncoder<float> sparse(cfg);
        runtime::StreamingPipeline p(runtime::borrow_model_bundle(seq, cfg, &sparse, &cfg), 1);
        std::vector<float> x(54);
        auto step = [&](int64_t t) {
            for (int k = 0; k < 54; ++k) x[static_cast<size_t>(k)] = static_cast<float>(std::sin(0.02 * double(t * (k + 1))));
            return p.step(x.data())[0];
        };
        int64_t t = 0;
        for (; t < cfg.window + 5; ++t) step(t);
        set_num_threads(2);
        parallel_chunks(8, 2, [](int64_t) {});  // the worker thread exists (started here, or by an earlier test)
        AllocationWindow window;
        double checksum = 0;
        for (int64_t end = t + 40; t < end; ++t) checksum += double(step(t));
        window.stop();
        CHECK(g_news.load() == 0);
        CAPTURE(g_eigen_first);
        CHECK(g_eigen_violations.load() == 0);
        CHECK(std::isfinite(checksum));
    }
    set_num_threads(saved);
}

TEST_CASE("no-alloc: 200 steady-state steps allocate nothing (demo-size and gemm-panel-size models, 1 and 2 threads, "
          "fp32 and bf16 where the CPU has it)") {
    const int saved = num_threads();
    std::vector<kernels::Precision> precisions = {kernels::Precision::fp32};
    if (kernels::cpu_supports_bf16() && kernels::kernel_path() == kernels::KernelPath::avx512)
        precisions.push_back(kernels::Precision::bf16);
    for (int threads : {1, 2})
    for (kernels::Precision precision : precisions) {
        for (const model::Config& cfg : {config(32, 64, 32, 60), config(128, 256, 64, 20)}) {
            CAPTURE(threads);
            CAPTURE(cfg.model.sparse.d_model);
            CAPTURE(kernels::precision_name(precision));
            const Counts c = steady_state_allocations(cfg, threads, precision);
            CHECK(c.news == 0);
            CAPTURE(c.first);
            CHECK(c.eigen == 0);
            CHECK(std::isfinite(c.checksum));
        }
    }
    set_num_threads(saved);
}
