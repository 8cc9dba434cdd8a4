// The kernel library (include/sparsepose/core/kernels/): every fast kernel against its plain `_ref`
// beside it (double-precision loops written from the formulas at the top of each header), on EVERY kernel
// path the CPU has (avx512, avx2, portable; forced with kernels::set_kernel_path), plus the run-time
// dispatch's error paths and the streaming pipeline end to end on each path against ReferencePipeline
// (the models' own infer(), i.e. the training ops).
// Where expected numbers come from: the `_ref` functions (double-precision accumulation); for the
// pipeline, ReferencePipeline; thread independence: the 1-thread result of the same kernel, bit for bit.
// CI runs this suite once per path as well (SPARSEPOSE_KERNEL=avx512|avx2|portable), so that the default
// path of every other suite is also exercised.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <sparsepose/core/error.hpp>
#include <sparsepose/core/kernels.hpp>
#include <sparsepose/core/parallel.hpp>
#include <sparsepose/core/rng.hpp>
#include <sparsepose/runtime/pipeline.hpp>
#include <sparsepose/runtime/reference_pipeline.hpp>
#include <string>
#include <thread>
#include <utility>
#include <vector>

namespace test_core_kernels {

namespace k = sparsepose::kernels;

// Restores the kernel path and the thread count when a test ends.
struct PathGuard {
    k::KernelPath saved = k::kernel_path();
    int threads = sparsepose::num_threads();
    ~PathGuard() {
        k::set_kernel_path(saved);
        sparsepose::set_num_threads(threads);
    }
};

inline std::vector<k::KernelPath> supported_paths() {
    std::vector<k::KernelPath> p;
    for (k::KernelPath q : {k::KernelPath::avx512, k::KernelPath::avx2, k::KernelPath::portable})
        if (k::cpu_supports(q)) p.push_back(q);
    return p;
}

// Every (kernel path, precision) pair this CPU runs: fp32 on every path, bf16 on AVX-512 with AVX512_BF16.
inline std::vector<std::pair<k::KernelPath, k::Precision>> paths_and_precisions() {
    std::vector<std::pair<k::KernelPath, k::Precision>> out;
    for (k::KernelPath path : supported_paths()) {
        out.emplace_back(path, k::Precision::fp32);
        if (path == k::KernelPath::avx512 && k::cpu_supports_bf16()) out.emplace_back(path, k::Precision::bf16);
    }
    return out;
}

inline std::vector<float> random_vector(size_t n, uint64_t seed, float lo = -1.0f, float hi = 1.0f) {
    sparsepose::Rng rng(seed);
    std::vector<float> v(n);
    for (float& x : v) x = static_cast<float>(lo + (hi - lo) * rng.uniform());
    return v;
}

inline double max_abs_diff(const std::vector<float>& a, const std::vector<float>& b) {
    double e = 0;
    for (size_t i = 0; i < a.size(); ++i) e = std::max(e, std::abs(double(a[i]) - double(b[i])));
    return e;
}

TEST_CASE("kernels: the CPU check knows this CPU and the default path is one it has") {
    CHECK(k::cpu_supports(k::KernelPath::portable));
    CHECK(k::cpu_supports(k::best_kernel_path()));
    CHECK(k::cpu_supports(k::kernel_path()));
    if (k::cpu_supports(k::KernelPath::avx512)) CHECK(k::cpu_supports(k::KernelPath::avx2));
    const char* env = std::getenv("SPARSEPOSE_KERNEL");
    if (env != nullptr && *env != '\0') CHECK(std::string(k::kernel_path_name(k::kernel_path())) == env);
}

TEST_CASE("kernels: a bad path name or a path the CPU lacks is a clear error") {
    PathGuard guard;
    CHECK_THROWS_WITH_AS(k::parse_kernel_path("avx1024", "environment variable SPARSEPOSE_KERNEL"),
                         doctest::Contains("SPARSEPOSE_KERNEL='avx1024' is not a kernel path (use avx512, avx2 or portable)"),
                         sparsepose::Error);
    CHECK(k::parse_kernel_path("avx2", "x") == k::KernelPath::avx2);
    for (k::KernelPath p : {k::KernelPath::avx512, k::KernelPath::avx2}) {
        if (k::cpu_supports(p)) {
            CHECK_NOTHROW(k::set_kernel_path(p));
            CHECK(k::kernel_path() == p);
        } else {
            // The message names the instruction set the path needs.
            CHECK_THROWS_WITH_AS(k::set_kernel_path(p), doctest::Contains(k::kernel_path_requirement(p)), sparsepose::Error);
        }
    }
    CHECK(std::string(k::kernel_path_requirement(k::KernelPath::avx512)).find("AVX-512F") != std::string::npos);
    CHECK(std::string(k::kernel_path_requirement(k::KernelPath::avx2)).find("AVX2") != std::string::npos);
}

TEST_CASE("gemm_packed: every path against gemm_packed_ref, edge shapes, bias, accumulate") {
    PathGuard guard;
    struct Dims {
        int64_t M, N, K;
    };
    // Row blocks of 1..6 rows, panels partial / whole / several groups, depth blocks partial and several.
    const std::vector<Dims> dims = {{1, 1, 1},   {1, 132, 128}, {2, 16, 3},    {5, 17, 7},    {6, 64, 33},
                                    {7, 65, 257}, {13, 100, 300}, {61, 130, 54}, {61, 512, 64}, {60, 512, 128}};
    for (k::KernelPath path : supported_paths())
        for (const Dims& d : dims)
            for (int variant = 0; variant < 3; ++variant) {  // 0: plain, 1: bias, 2: bias + accumulate
                const int64_t lda = d.K + 3, ldc = d.N + 5;
                const std::vector<float> A = random_vector(static_cast<size_t>(d.M * lda), 1 + d.M);
                const std::vector<float> W = random_vector(static_cast<size_t>(d.N * d.K), 2 + d.N);
                const std::vector<float> bias = random_vector(static_cast<size_t>(d.N), 3);
                std::vector<float> C = random_vector(static_cast<size_t>(d.M * ldc), 4), R = C;
                const k::PackedWeights P = k::pack_weights(W.data(), d.N, d.K, d.K, "test.weight");
                const float* b = variant > 0 ? bias.data() : nullptr;
                k::gemm_packed(d.M, A.data(), lda, P, b, variant == 2, C.data(), ldc, path);
                k::gemm_packed_ref(d.M, d.N, d.K, A.data(), lda, W.data(), d.K, b, variant == 2, R.data(), ldc);
                INFO("path=", std::string(k::kernel_path_name(path)), " M=", d.M, " N=", d.N, " K=", d.K, " variant=", variant);
                // Values are sums of K products of numbers in [-1, 1]: float rounding ~ K * 1e-7.
                CHECK(max_abs_diff(C, R) <= 2e-6 * double(d.K) + 1e-6);  // padding columns of C untouched too
            }
}

TEST_CASE("gemm_packed: results do not depend on the thread count (bit-identical at 1 and 2 threads)") {
    PathGuard guard;
    const int64_t M = 61, N = 1536, K = 512;
    const std::vector<float> A = random_vector(static_cast<size_t>(M * K), 11), W = random_vector(static_cast<size_t>(N * K), 12),
                             bias = random_vector(static_cast<size_t>(N), 13);
    const k::PackedWeights P = k::pack_weights(W.data(), N, K, K);
    for (k::KernelPath path : supported_paths()) {
        std::vector<float> one(static_cast<size_t>(M * N)), two(static_cast<size_t>(M * N));
        sparsepose::set_num_threads(1);
        k::gemm_packed(M, A.data(), K, P, bias.data(), false, one.data(), N, path);
        sparsepose::set_num_threads(2);
        k::gemm_packed(M, A.data(), K, P, bias.data(), false, two.data(), N, path);
        INFO("path=", std::string(k::kernel_path_name(path)));
        CHECK(one == two);
    }
}

TEST_CASE("weight prefetch: the next group's lines are prefetched and change no value (fp32 and bf16 panels)") {
    // panel_kernels.hpp: a tile prefetches its share of the NEXT column group's panels. Expected values: the
    // same product without the prefetch (GroupPrefetch off), bit for bit; the shares: the split written at
    // the top of panel_kernels.hpp (row block b of B takes lines [b L / B, (b + 1) L / B) of the L lines).
    PathGuard guard;
    if (!k::cpu_supports(k::KernelPath::avx512)) return;
    const int64_t K = 96;
    for (int64_t M : {1, 5, 61}) {
        for (int64_t N : {40, 200}) {  // one partial group; three whole groups and a partial fourth
            const std::vector<float> A = random_vector(static_cast<size_t>(M * K), 31),
                                     W = random_vector(static_cast<size_t>(N * K), 32),
                                     bias = random_vector(static_cast<size_t>(N), 33);
            const k::PackedWeights P = k::pack_weights(W.data(), N, K, K);
            const int64_t groups = k::group_count(N), blocks = k::detail::row_blocks(M);
            // The lines each (group, row block) tile is given, for every `after` hint: in range, out of range, unknown.
            for (int64_t after : {int64_t(-1), int64_t(0), groups - 1, groups + 3}) {
                std::vector<int64_t> first(static_cast<size_t>(groups * blocks), -1), count(first.size(), 0);
                std::vector<float> c(static_cast<size_t>(M * N));  // the tiles compute nothing here
                k::detail::for_each_microtile(
                    0, groups, 0, blocks, M, N, nullptr, false, c.data(), N, P.panels(), K * k::kPanel * 4,
                    k::detail::GroupPrefetch{true, after},
                    [&](int64_t i0, int64_t, int64_t p0, int64_t, const float*, float*, int64_t, k::detail::PrefetchLines pf) {
                        int64_t rb = 0;
                        while (k::detail::row_block_start(M, rb) < i0) ++rb;
                        const size_t at = static_cast<size_t>(p0 / k::kGroupPanels * blocks + rb);
                        first[at] = pf.lines > 0 ? (pf.start - reinterpret_cast<const char*>(P.panels())) / 64 : -1;
                        count[at] = pf.lines;
                    });
                for (int64_t g = 0; g < groups; ++g) {
                    const int64_t next = g + 1 < groups ? g + 1 : after;
                    const bool any = next >= 0 && next < groups && next != g;
                    const int64_t panels = any ? std::min(k::kGroupPanels, k::panel_count(N) - next * k::kGroupPanels) : 0;
                    const int64_t lines = panels * K * k::kPanel * 4 / 64, base = any ? next * k::kGroupPanels * K * k::kPanel * 4 / 64 : 0;
                    int64_t covered = 0;
                    for (int64_t rb = 0; rb < blocks; ++rb) {
                        const size_t at = static_cast<size_t>(g * blocks + rb);
                        INFO("M=", M, " N=", N, " after=", after, " group=", g, " row block=", rb);
                        CHECK(count[at] == lines * (rb + 1) / blocks - lines * rb / blocks);
                        if (count[at] > 0) CHECK(first[at] == base + lines * rb / blocks);
                        covered += count[at];
                    }
                    CHECK(covered == lines);
                }
            }
            // The products with and without the prefetch, fp32 and bf16 panels, bit for bit.
            std::vector<float> with(static_cast<size_t>(M * N)), without(with.size());
            k::detail::panel_product(k::KernelPath::avx512, k::detail::LhsLayout::rows, 0, groups, 0, blocks, M, N, K,
                                     A.data(), K, P.panels(), bias.data(), false, with.data(), N, k::detail::prefetch_then(1));
            k::detail::panel_product(k::KernelPath::avx512, k::detail::LhsLayout::rows, 0, groups, 0, blocks, M, N, K,
                                     A.data(), K, P.panels(), bias.data(), false, without.data(), N);
            CHECK(with == without);
            if (k::cpu_supports_bf16()) {
                const k::PackedWeights P16 = k::pack_weights(W.data(), N, K, K, "w", k::Precision::bf16);
                const uint32_t* a2 = k::detail::bf16_pairs_of(M, A.data(), K, P16);
                k::detail::packed_groups_bf16(0, groups, M, a2, P16, bias.data(), false, with.data(), N,
                                              k::detail::prefetch_then(0));
                k::detail::packed_groups_bf16(0, groups, M, a2, P16, bias.data(), false, without.data(), N,
                                              k::detail::GroupPrefetch{});
                CHECK(with == without);
            }
        }
    }
}

TEST_CASE("gemm_packed: bad shapes and unpacked weights are clear errors naming the tensor") {
    const std::vector<float> W(12, 1.0f);
    CHECK_THROWS_WITH_AS(k::pack_weights(W.data(), 3, 4, 2, "encoder.layers.0.linear1.weight"),
                         doctest::Contains("encoder.layers.0.linear1.weight"), sparsepose::Error);
    CHECK_THROWS_WITH_AS(k::pack_weights(W.data(), 0, 4, 4, "head.weight"), doctest::Contains("head.weight"),
                         sparsepose::Error);
    k::PackedWeights empty;
    std::vector<float> A(4), C(3);
    CHECK_THROWS_WITH_AS(k::gemm_packed(1, A.data(), 4, empty, nullptr, false, C.data(), 3),
                         doctest::Contains("never packed"), sparsepose::Error);
    const k::PackedWeights P = k::pack_weights(W.data(), 3, 4, 4);
    CHECK_THROWS_WITH_AS(k::gemm_packed(1, A.data(), 2, P, nullptr, false, C.data(), 3), doctest::Contains("lda 2"),
                         sparsepose::Error);
}

TEST_CASE("pack_weights: the panel layout, zero padding, and repacking in place") {
    const int64_t N = 18, K = 3;
    std::vector<float> W(static_cast<size_t>(N * K));
    for (int64_t i = 0; i < N * K; ++i) W[static_cast<size_t>(i)] = float(i);
    k::PackedWeights P = k::pack_weights(W.data(), N, K, K);
    CHECK(P.panel_count() == 2);
    CHECK(reinterpret_cast<uintptr_t>(P.panels()) % 64 == 0);
    for (int64_t p = 0; p < 2; ++p)
        for (int64_t kk = 0; kk < K; ++kk)
            for (int64_t j = 0; j < 16; ++j) {
                const int64_t row = p * 16 + j;
                CHECK(P.panels()[(p * K + kk) * 16 + j] == (row < N ? W[static_cast<size_t>(row * K + kk)] : 0.0f));
            }
    const float* before = P.storage.data();
    W[0] = 42.0f;
    k::pack_weights(W.data(), N, K, K, P);  // same size: the storage is reused (no allocation per optimizer step)
    CHECK(P.storage.data() == before);
    CHECK(P.panels()[0] == 42.0f);
}

TEST_CASE("pack_panels (op(B) = B and B^T, scaled) and pack_row_blocks: the layouts, element by element") {
    // Expected: the layout formulas at the top of panel_kernels.hpp, evaluated here index by index.
    const int64_t K = 5, N = 21, ldb = 24;  // two panels, the second with 5 of 16 columns
    const std::vector<float> B = random_vector(static_cast<size_t>(K * ldb), 41), Bt = random_vector(static_cast<size_t>(N * ldb), 42);
    std::vector<float> plain(static_cast<size_t>(k::packed_floats(K, N)), -1.0f), trans = plain;
    k::pack_panels(false, K, N, B.data(), ldb, 0.5f, plain.data());
    k::pack_panels(true, K, N, Bt.data(), ldb, 1.0f, trans.data());
    int64_t wrong = 0;
    for (int64_t p = 0; p < k::panel_count(N); ++p)
        for (int64_t kk = 0; kk < K; ++kk)
            for (int64_t j = 0; j < k::kPanel; ++j) {
                const int64_t col = p * k::kPanel + j;
                const size_t at = static_cast<size_t>((p * K + kk) * k::kPanel + j);
                wrong += plain[at] != (col < N ? 0.5f * B[static_cast<size_t>(kk * ldb + col)] : 0.0f);
                wrong += trans[at] != (col < N ? Bt[static_cast<size_t>(col * ldb + kk)] : 0.0f);
            }
    CHECK(wrong == 0);
    // Row blocks of op(A) = A^T, A stored [K, M]: 13 rows -> blocks of 5, 4, 4 (balanced).
    const int64_t M = 13, lda = 15;
    REQUIRE(k::detail::row_blocks(M) == 3);
    const std::vector<float> A = random_vector(static_cast<size_t>(K * lda), 43);
    std::vector<float> blocks(static_cast<size_t>(M * K), -1.0f);
    k::detail::pack_row_blocks(M, K, A.data(), lda, 0, 3, blocks.data());
    wrong = 0;
    for (int64_t rb = 0; rb < 3; ++rb) {
        const int64_t i0 = k::detail::row_block_start(M, rb), mr = k::detail::row_block_start(M, rb + 1) - i0;
        for (int64_t kk = 0; kk < K; ++kk)
            for (int64_t i = 0; i < mr; ++i)
                wrong += blocks[static_cast<size_t>(i0 * K + kk * mr + i)] != A[static_cast<size_t>(kk * lda + i0 + i)];
    }
    CHECK(wrong == 0);
}

TEST_CASE("bf16: rounding to nearest even, NaN, and the precision names") {
    // Expected values: bf16 keeps float32's top 16 bits; 1 + 2^-8 is halfway between 1 and 1 + 2^-7 and goes
    // to the even neighbour 1; 1 + 3 * 2^-8 is halfway between 1 + 2^-7 and 1 + 2^-6 and goes up.
    CHECK(k::round_to_bf16(1.0f) == 1.0f);
    CHECK(k::round_to_bf16(1.0f + std::ldexp(1.0f, -8)) == 1.0f);
    CHECK(k::round_to_bf16(1.0f + 3 * std::ldexp(1.0f, -8)) == 1.0f + std::ldexp(1.0f, -6));
    CHECK(k::round_to_bf16(1.0f + std::ldexp(1.0f, -7)) == 1.0f + std::ldexp(1.0f, -7));
    CHECK(k::round_to_bf16(-2.5f) == -2.5f);
    CHECK(std::isnan(k::round_to_bf16(std::numeric_limits<float>::quiet_NaN())));
    CHECK(std::isinf(k::round_to_bf16(std::numeric_limits<float>::max())));  // beyond bf16's largest finite
    CHECK(k::float_to_bf16(1.0f) == 0x3f80);
    CHECK(k::parse_precision("bf16", "--precision") == k::Precision::bf16);
    CHECK(k::parse_precision("fp32", "--precision") == k::Precision::fp32);
    CHECK_THROWS_WITH_AS(k::parse_precision("fp16", "--precision"),
                         doctest::Contains("--precision='fp16' is not a precision (use fp32 or bf16)"), sparsepose::Error);
}

TEST_CASE("gemm_packed with bf16 weights against gemm_packed_bf16_ref; thread independence; the CPU check") {
    PathGuard guard;
    if (!k::cpu_supports_bf16()) {
        // This CPU lacks AVX512_BF16: asking for bf16 products is a clear error naming the instructions.
        const std::vector<float> W(64, 0.5f), A(4, 1.0f);
        std::vector<float> C(16);
        const k::PackedWeights P = k::pack_weights(W.data(), 16, 4, 4, "head.weight", k::Precision::bf16);
        CHECK_THROWS_WITH_AS(k::gemm_packed(1, A.data(), 4, P, nullptr, false, C.data(), 16),
                             doctest::Contains("AVX512_BF16"), sparsepose::Error);
        return;
    }
    struct Dims {
        int64_t M, N, K;
    };
    // Odd K (a half pair), partial panels, several pair blocks (K > 256), 61-row products.
    const std::vector<Dims> dims = {{1, 1, 1},     {1, 132, 128}, {2, 16, 3},    {5, 17, 7},    {6, 64, 33},
                                    {7, 65, 257}, {13, 100, 300}, {61, 130, 54}, {61, 512, 64}, {3, 48, 1025}};
    for (const Dims& d : dims)
        for (int variant = 0; variant < 3; ++variant) {  // 0: plain, 1: bias, 2: bias + accumulate
            const int64_t lda = d.K + 3, ldc = d.N + 5;
            const std::vector<float> A = random_vector(static_cast<size_t>(d.M * lda), 21 + d.M);
            const std::vector<float> W = random_vector(static_cast<size_t>(d.N * d.K), 22 + d.N);
            const std::vector<float> bias = random_vector(static_cast<size_t>(d.N), 23);
            std::vector<float> C = random_vector(static_cast<size_t>(d.M * ldc), 24), R = C, F = C;
            const k::PackedWeights P = k::pack_weights(W.data(), d.N, d.K, d.K, "test.weight", k::Precision::bf16);
            const float* b = variant > 0 ? bias.data() : nullptr;
            k::gemm_packed(d.M, A.data(), lda, P, b, variant == 2, C.data(), ldc, k::KernelPath::avx512);
            k::gemm_packed_bf16_ref(d.M, d.N, d.K, A.data(), lda, W.data(), d.K, b, variant == 2, R.data(), ldc);
            k::gemm_packed_ref(d.M, d.N, d.K, A.data(), lda, W.data(), d.K, b, variant == 2, F.data(), ldc);
            INFO("M=", d.M, " N=", d.N, " K=", d.K, " variant=", variant);
            // Against the bf16 reference: only float32 accumulation order differs.
            CHECK(max_abs_diff(C, R) <= 2e-6 * double(d.K) + 1e-6);
            // Against float32: each factor is off by up to 2^-9 relatively; sums of K products of
            // [-1, 1] values, random signs: a few times 2^-8 sqrt(K) / 3 at most (a sanity bound, not the ref).
            CHECK(max_abs_diff(C, F) <= 0.02 * std::sqrt(double(d.K)) + 1e-3);
            CHECK(max_abs_diff(C, F) > 0.0);  // bf16 really was used
        }
    // Bit-identical at 1 and 2 threads.
    const int64_t M = 61, N = 1536, K = 512;
    const std::vector<float> A = random_vector(static_cast<size_t>(M * K), 31), W = random_vector(static_cast<size_t>(N * K), 32);
    const k::PackedWeights P = k::pack_weights(W.data(), N, K, K, "w", k::Precision::bf16);
    std::vector<float> one(static_cast<size_t>(M * N)), two(one.size());
    sparsepose::set_num_threads(1);
    k::gemm_packed(M, A.data(), K, P, nullptr, false, one.data(), N, k::KernelPath::avx512);
    sparsepose::set_num_threads(2);
    k::gemm_packed(M, A.data(), K, P, nullptr, false, two.data(), N, k::KernelPath::avx512);
    CHECK(one == two);
    // bf16 runs on the avx512 path only: another path is a clear error naming it.
    if (k::cpu_supports(k::KernelPath::avx2))
        CHECK_THROWS_WITH_AS(k::gemm_packed(M, A.data(), K, P, nullptr, false, one.data(), N, k::KernelPath::avx2),
                             doctest::Contains("the path in use is 'avx2'"), sparsepose::Error);
}

TEST_CASE("pack_weights in bf16: the pair layout, zero padding of an odd depth") {
    const int64_t N = 18, K = 3;
    std::vector<float> W(static_cast<size_t>(N * K));
    for (int64_t i = 0; i < N * K; ++i) W[static_cast<size_t>(i)] = float(i) + 0.25f;
    const k::PackedWeights P = k::pack_weights(W.data(), N, K, K, "w", k::Precision::bf16);
    CHECK(P.precision == k::Precision::bf16);
    CHECK(P.pair_count() == 2);
    CHECK(reinterpret_cast<uintptr_t>(P.panels_bf16()) % 64 == 0);
    CHECK(P.storage.empty());  // no float32 panels kept
    for (int64_t p = 0; p < 2; ++p)
        for (int64_t kp = 0; kp < 2; ++kp)
            for (int64_t j = 0; j < 16; ++j)
                for (int64_t t = 0; t < 2; ++t) {
                    const int64_t row = p * 16 + j, kk = 2 * kp + t;
                    const float want = row < N && kk < K ? k::round_to_bf16(W[static_cast<size_t>(row * K + kk)]) : 0.0f;
                    CHECK(k::bf16_to_float_bits(P.panels_bf16()[((p * 2 + kp) * 16 + j) * 2 + t]) == want);
                }
}

TEST_CASE("layer_norm_row: against layer_norm_row_ref, with and without residual / affine, in place") {
    for (int64_t C : {1, 7, 16, 17, 64, 512, 513}) {
        const std::vector<float> x = random_vector(static_cast<size_t>(C), 20, -3, 5), r = random_vector(static_cast<size_t>(C), 21),
                                 w = random_vector(static_cast<size_t>(C), 22), b = random_vector(static_cast<size_t>(C), 23);
        for (int variant = 0; variant < 3; ++variant) {
            const float* res = variant >= 1 ? r.data() : nullptr;
            const float* pw = variant == 2 ? w.data() : nullptr;
            const float* pb = variant == 2 ? b.data() : nullptr;
            std::vector<float> out(static_cast<size_t>(C)), ref(static_cast<size_t>(C)), xhat(static_cast<size_t>(C));
            float rstd = 0;
            k::layer_norm_row<float>(C, x.data(), res, pw, pb, 1e-5f, out.data(), xhat.data(), &rstd);
            k::layer_norm_row_ref<float>(C, x.data(), res, pw, pb, 1e-5f, ref.data());
            INFO("C=", C, " variant=", variant);
            CHECK(max_abs_diff(out, ref) < 2e-5);
            CHECK(rstd > 0);
            std::vector<float> inplace = x;  // out aliasing in
            k::layer_norm_row<float>(C, inplace.data(), res, pw, pb, 1e-5f, inplace.data());
            CHECK(inplace == out);
        }
    }
}

TEST_CASE("softmax_row / log_softmax_row: against the references, masked keys, a fully masked row") {
    const float ninf = -std::numeric_limits<float>::infinity();
    for (int64_t n : {1, 5, 61, 200}) {
        std::vector<float> s = random_vector(static_cast<size_t>(n), 30, -20, 20), ref = s;
        if (n > 2) s[1] = ref[1] = ninf;
        CHECK(k::softmax_row(n, s.data()));
        CHECK(k::softmax_row_ref(n, ref.data()));
        CHECK(max_abs_diff(s, ref) < 1e-6);
        if (n > 2) CHECK(s[1] == 0.0f);
        std::vector<float> l = random_vector(static_cast<size_t>(n), 31, -20, 20), lref = l;
        k::log_softmax_row(n, l.data());
        k::log_softmax_row_ref(n, lref.data());
        CHECK(max_abs_diff(l, lref) < 1e-5);
    }
    std::vector<float> masked(4, ninf);
    CHECK_FALSE(k::softmax_row(4, masked.data()));
    CHECK(masked == std::vector<float>(4, 0.0f));
    // Masked keys in a full block of 16 and in the tail block are exactly 0 (not the 3e-39 that the SSE
    // packet exp gives for -inf); equal scores give bit-identical weights wherever they sit in the row (every
    // entry takes the same exp, full block or tail). Expected: 0 and 1 / 30 from the definition.
    std::vector<float> row(37);
    for (size_t j = 0; j < row.size(); ++j) row[j] = j % 5 == 3 ? ninf : 2.5f;
    const int64_t kept = 37 - 7;  // j = 3, 8, ..., 33 are masked
    CHECK(k::softmax_row(37, row.data()));
    for (size_t j = 0; j < row.size(); ++j) {
        INFO("j=", j);
        if (j % 5 == 3)
            CHECK(row[j] == 0.0f);
        else
            CHECK(row[j] == row[0]);
    }
    CHECK(std::abs(double(row[0]) - 1.0 / double(kept)) < 1e-7);
}

TEST_CASE("lane_sum / lane_max: the documented order (16 lanes, then a fixed tree), against the plain sum") {
    for (int64_t n : {0, 1, 15, 16, 17, 61, 512, 513}) {
        const std::vector<float> x = random_vector(static_cast<size_t>(n), 40 + n, -3, 5);
        const float s = k::lane_sum<float>(n, [&](int64_t j) { return x[size_t(j)]; });
        // The order written out: lane k sums x[k], x[k + 16], ...; then lanes k and k + 8, k + 4, k + 2, k + 1.
        float lanes[16] = {};
        for (int64_t j = 0; j < n; ++j) lanes[j % 16] += x[size_t(j)];
        for (int w = 8; w >= 1; w /= 2)
            for (int q = 0; q < w; ++q) lanes[q] += lanes[q + w];
        INFO("n=", n);
        CHECK(s == lanes[0]);  // bit for bit: the order is the kernel's contract
        const double ref = k::lane_sum_ref(n, [&](int64_t j) { return x[size_t(j)]; });
        CHECK(std::abs(double(s) - ref) <= 1e-6 * double(n) * 5 + 1e-12);
        const float m = k::lane_max<float>(n, -std::numeric_limits<float>::infinity(), [&](int64_t j) { return x[size_t(j)]; });
        CHECK(m == (n ? *std::max_element(x.begin(), x.end()) : -std::numeric_limits<float>::infinity()));
    }
}

TEST_CASE("gemm_packed_activation equals gemm_packed then bias_activation, bit for bit, on every path and thread count") {
    PathGuard guard;
    struct Dims {
        int64_t M, N, K;
    };
    const std::vector<Dims> dims = {{1, 100, 64}, {7, 65, 33}, {61, 1024, 512}};
    for (const auto& path_precision : paths_and_precisions()) {
            const k::KernelPath path = path_precision.first;
            const k::Precision prec = path_precision.second;
            for (const Dims& d : dims)
                for (k::Activation act : {k::Activation::relu, k::Activation::gelu, k::Activation::gelu_tanh})
                    for (int nt : {1, 2}) {
                        sparsepose::set_num_threads(nt);
                        const int64_t ldc = d.N + 3;
                        const std::vector<float> A = random_vector(static_cast<size_t>(d.M * d.K), 50 + d.M);
                        const std::vector<float> W = random_vector(static_cast<size_t>(d.N * d.K), 51 + d.N, -0.2f, 0.2f);
                        const std::vector<float> bias = random_vector(static_cast<size_t>(d.N), 52);
                        const k::PackedWeights P = k::pack_weights(W.data(), d.N, d.K, d.K, "test.weight", prec);
                        std::vector<float> fused(static_cast<size_t>(d.M * ldc), 7.0f), twopass = fused, ref = fused;
                        k::gemm_packed_activation(d.M, A.data(), d.K, P, bias.data(), act, fused.data(), ldc, path);
                        k::gemm_packed(d.M, A.data(), d.K, P, nullptr, false, twopass.data(), ldc, path);
                        for (int64_t i = 0; i < d.M; ++i) k::bias_activation(d.N, twopass.data() + i * ldc, bias.data(), act);
                        INFO("path=", std::string(k::kernel_path_name(path)), " bf16=", prec == k::Precision::bf16, " M=", d.M,
                             " N=", d.N, " threads=", nt);
                        CHECK(fused == twopass);  // padding columns (7.0) untouched in both
                        // Against the plain references (fp32: the product within float rounding of K terms).
                        if (prec == k::Precision::fp32) {
                            k::gemm_packed_ref(d.M, d.N, d.K, A.data(), d.K, W.data(), d.K, nullptr, false, ref.data(), ldc);
                            for (int64_t i = 0; i < d.M; ++i) k::bias_activation_ref(d.N, ref.data() + i * ldc, bias.data(), act);
                            CHECK(max_abs_diff(fused, ref) <= 2e-6 * double(d.K) + 1e-5);
                        }
                    }
        }
}

TEST_CASE("gemm_packed_activation_beside: the side task runs once, on the calling thread; the product is unchanged") {
    PathGuard guard;
    const int64_t M = 61, N = 1024, K = 512;  // above the parallel size: the side task is a chunk of the job
    const std::vector<float> A = random_vector(static_cast<size_t>(M * K), 80);
    const std::vector<float> W = random_vector(static_cast<size_t>(N * K), 81, -0.1f, 0.1f);
    const std::vector<float> bias = random_vector(static_cast<size_t>(N), 82);
    for (k::KernelPath path : supported_paths())
        for (int nt : {1, 2}) {
            sparsepose::set_num_threads(nt);
            const k::PackedWeights P = k::pack_weights(W.data(), N, K, K, "test.weight");
            std::vector<float> plain(static_cast<size_t>(M * N)), beside = plain;
            k::gemm_packed_activation(M, A.data(), K, P, bias.data(), k::Activation::gelu, plain.data(), N, path);
            // The side task: a small product of its own (as the tracker's LSTM steps are), counted.
            int calls = 0;
            bool on_caller = true;
            const std::thread::id caller = std::this_thread::get_id();
            std::vector<float> side_out(static_cast<size_t>(3 * N)), side_ref = side_out;
            k::gemm_packed_activation_beside(M, A.data(), K, P, bias.data(), k::Activation::gelu, beside.data(), N,
                                             [&] {
                                                 ++calls;
                                                 on_caller = on_caller && std::this_thread::get_id() == caller;
                                                 k::gemm_packed(3, A.data(), K, P, nullptr, false, side_out.data(), N, path);
                                             },
                                             path);
            k::gemm_packed(3, A.data(), K, P, nullptr, false, side_ref.data(), N, path);
            INFO("path=", std::string(k::kernel_path_name(path)), " threads=", nt);
            CHECK(calls == 1);
            CHECK(on_caller);             // a worker never holds it
            CHECK(beside == plain);       // bit for bit
            CHECK(side_out == side_ref);  // the side task's own product, as on the calling thread alone
        }
}

TEST_CASE("gemm_packed_per_head: every head's q, k, v columns are done when its task runs; C equals gemm_packed") {
    PathGuard guard;
    struct Dims {
        int64_t M, D, heads, K;
    };
    // The paper size's q | k | v (D 512, 4 heads of 128), and a small one below the parallel size.
    const std::vector<Dims> dims = {{61, 512, 4, 512}, {5, 128, 2, 40}};
    for (const auto& path_precision : paths_and_precisions()) {
            const k::KernelPath path = path_precision.first;
            const k::Precision prec = path_precision.second;
            for (const Dims& d : dims)
                for (int nt : {1, 2}) {
                    sparsepose::set_num_threads(nt);
                    const int64_t N = 3 * d.D, dh = d.D / d.heads, ldc = N + 5;
                    const std::vector<float> A = random_vector(static_cast<size_t>(d.M * d.K), 90 + d.M);
                    const std::vector<float> W = random_vector(static_cast<size_t>(N * d.K), 91, -0.1f, 0.1f);
                    const std::vector<float> bias = random_vector(static_cast<size_t>(N), 92);
                    const k::PackedWeights P = k::pack_weights(W.data(), N, d.K, d.K, "test.in_proj_weight", prec);
                    std::vector<float> expect(static_cast<size_t>(d.M * ldc), 7.0f), C = expect;
                    k::gemm_packed(d.M, A.data(), d.K, P, bias.data(), false, expect.data(), ldc, path);
                    std::vector<int> calls(static_cast<size_t>(d.heads), 0), complete(static_cast<size_t>(d.heads), 1);
                    k::gemm_packed_per_head(d.M, A.data(), d.K, P, bias.data(), C.data(), ldc, 3, d.heads,
                                            [&](int64_t h) {
                                                ++calls[static_cast<size_t>(h)];
                                                for (int64_t part = 0; part < 3; ++part)
                                                    for (int64_t i = 0; i < d.M; ++i)
                                                        for (int64_t j = part * d.D + h * dh; j < part * d.D + (h + 1) * dh; ++j)
                                                            if (C[static_cast<size_t>(i * ldc + j)] != expect[static_cast<size_t>(i * ldc + j)])
                                                                complete[static_cast<size_t>(h)] = 0;
                                            },
                                            path);
                    INFO("path=", std::string(k::kernel_path_name(path)), " bf16=", prec == k::Precision::bf16, " M=", d.M,
                         " threads=", nt);
                    CHECK(calls == std::vector<int>(static_cast<size_t>(d.heads), 1));
                    CHECK(complete == std::vector<int>(static_cast<size_t>(d.heads), 1));
                    CHECK(C == expect);  // bit for bit, padding columns (7.0) untouched
                    if (prec == k::Precision::fp32) {  // and the plain reference (double sums)
                        std::vector<float> ref(static_cast<size_t>(d.M * ldc), 7.0f);
                        k::gemm_packed_ref(d.M, N, d.K, A.data(), d.K, W.data(), d.K, bias.data(), false, ref.data(), ldc);
                        CHECK(max_abs_diff(C, ref) <= 2e-6 * double(d.K) + 1e-5);
                    }
                }
        }
    // Heads that are not whole 64-column groups: a clear error naming the sizes.
    const std::vector<float> W = random_vector(static_cast<size_t>(3 * 40 * 8), 93);
    const k::PackedWeights P = k::pack_weights(W.data(), 3 * 40, 8, 8, "test.in_proj_weight");
    std::vector<float> A(8), C(3 * 40);
    CHECK_THROWS_WITH_AS(k::gemm_packed_per_head(1, A.data(), 8, P, nullptr, C.data(), 3 * 40, 3, 4, [](int64_t) {}),
                         doctest::Contains("120 weight rows are not 3 parts of 4 heads of a multiple of 64 rows"),
                         sparsepose::Error);
}

TEST_CASE("bias_activation: relu, gelu (erf) and gelu_tanh against the references") {
    for (k::Activation a : {k::Activation::relu, k::Activation::gelu, k::Activation::gelu_tanh})
        for (bool with_bias : {false, true}) {
            const int64_t n = 300;
            std::vector<float> x = random_vector(static_cast<size_t>(n), 40, -6, 6), ref = x;
            const std::vector<float> b = random_vector(static_cast<size_t>(n), 41);
            k::bias_activation(n, x.data(), with_bias ? b.data() : nullptr, a);
            k::bias_activation_ref(n, ref.data(), with_bias ? b.data() : nullptr, a);
            INFO("activation=", int(a), " bias=", with_bias);
            CHECK(max_abs_diff(x, ref) < 2e-6);
            for (int64_t j = 0; j < n; ++j) CHECK(k::activate(a, ref[static_cast<size_t>(j)]) == doctest::Approx(k::activate(a, ref[static_cast<size_t>(j)])));
        }
    // Hand-worked values: gelu(1) = 0.5 (1 + erf(1/sqrt 2)) = 0.841344746; relu(-2) = 0.
    CHECK(k::gelu(1.0f) == doctest::Approx(0.841344746).epsilon(1e-6));
    CHECK(k::relu(-2.0f) == 0.0f);
}

TEST_CASE("attention_head: M queries over L keys against attention_head_ref (strided heads)") {
    for (int64_t M : {1, 5, 61})
        for (int64_t dh : {8, 128}) {
            const int64_t L = 61, ld = 3 * dh + 4;  // q | k | v of one head inside a wider row
            const std::vector<float> qkv = random_vector(static_cast<size_t>(std::max(M, L) * ld), 50 + M);
            std::vector<float> out(static_cast<size_t>(M * dh)), ref(static_cast<size_t>(M * dh)), P(static_cast<size_t>(M * L));
            const float scale = 1.0f / std::sqrt(float(dh));
            k::attention_head(M, L, dh, scale, qkv.data(), ld, qkv.data() + dh, ld, qkv.data() + 2 * dh, ld, out.data(), dh,
                              P.data());
            k::attention_head_ref(M, L, dh, scale, qkv.data(), ld, qkv.data() + dh, ld, qkv.data() + 2 * dh, ld, ref.data(),
                                  dh);
            INFO("M=", M, " dh=", dh);
            CHECK(max_abs_diff(out, ref) < 2e-6);
            double row = 0;
            for (int64_t j = 0; j < L; ++j) row += P[static_cast<size_t>(j)];
            CHECK(row == doctest::Approx(1.0).epsilon(1e-5));
            // With the caller's workspace (the runtime's way): the same values, bit for bit, on every path.
            for (k::KernelPath path : supported_paths()) {
                PathGuard guard;
                k::set_kernel_path(path);
                std::vector<float> own(out.size()), shared(out.size()), P2(P.size());
                std::vector<float> workspace(static_cast<size_t>(k::attention_workspace_floats(M, L, dh)), -7.0f);
                k::attention_head(M, L, dh, scale, qkv.data(), ld, qkv.data() + dh, ld, qkv.data() + 2 * dh, ld,
                                  own.data(), dh, P.data());
                k::attention_head(M, L, dh, scale, qkv.data(), ld, qkv.data() + dh, ld, qkv.data() + 2 * dh, ld,
                                  shared.data(), dh, P2.data(), workspace.data());
                INFO("path=", std::string(k::kernel_path_name(path)));
                CHECK(own == shared);
                CHECK(P == P2);
            }
        }
}

TEST_CASE("projected_attention: one query over projected keys and values, against forming them (ref and attention_head)") {
    // Oracle: projected_attention_ref forms k_j = Wk x_j + bk and v_j = Wv x_j + bv in double, then attends.
    // Also the form the runtime used before: k and v by a float product, then attention_head.
    for (int64_t L : {1, 7, 61})
        for (int64_t dh : {8, 128})
            for (bool with_bias : {false, true}) {
                const int64_t D = dh == 8 ? 40 : 512, ldx = D + 3, ldw = D + 5;
                const std::vector<float> X = random_vector(static_cast<size_t>(L * ldx), 70 + L, -2, 2);
                const std::vector<float> Wk = random_vector(static_cast<size_t>(dh * ldw), 71, -0.1f, 0.1f),
                                         Wv = random_vector(static_cast<size_t>(dh * ldw), 72, -0.1f, 0.1f),
                                         bk = random_vector(static_cast<size_t>(dh), 73),
                                         bv = random_vector(static_cast<size_t>(dh), 74),
                                         q = random_vector(static_cast<size_t>(dh), 75, -2, 2);
                const float scale = 1.0f / std::sqrt(float(dh));
                const float* bkp = with_bias ? bk.data() : nullptr;
                const float* bvp = with_bias ? bv.data() : nullptr;
                std::vector<float> out(static_cast<size_t>(dh)), ref(out.size()), formed(out.size());
                std::vector<float> u(static_cast<size_t>(D)), z(static_cast<size_t>(D)), P(static_cast<size_t>(L));
                k::projected_attention(L, D, dh, scale, q.data(), X.data(), ldx, Wk.data(), bkp, Wv.data(), bvp, ldw,
                                       out.data(), u.data(), z.data(), P.data());
                k::projected_attention_ref(L, D, dh, scale, q.data(), X.data(), ldx, Wk.data(), bkp, Wv.data(), bvp, ldw,
                                           ref.data());
                std::vector<float> kv(static_cast<size_t>(L * 2 * dh)), P2(static_cast<size_t>(L));
                k::gemm_packed_ref(L, dh, D, X.data(), ldx, Wk.data(), ldw, bkp, false, kv.data(), 2 * dh);
                k::gemm_packed_ref(L, dh, D, X.data(), ldx, Wv.data(), ldw, bvp, false, kv.data() + dh, 2 * dh);
                k::attention_head(1, L, dh, scale, q.data(), dh, kv.data(), 2 * dh, kv.data() + dh, 2 * dh, formed.data(),
                                  dh, P2.data());
                INFO("L=", L, " dh=", dh, " D=", D, " bias=", with_bias);
                double big = 0;
                for (float r : ref) big = std::max(big, double(std::fabs(r)));
                CHECK(big > 0.05);  // not a degenerate case
                CHECK(max_abs_diff(out, ref) < 1e-5);
                CHECK(max_abs_diff(out, formed) < 1e-5);
                CHECK(max_abs_diff(P, P2) < 1e-6);
                double row = 0;
                for (float p : P) row += p;
                CHECK(row == doctest::Approx(1.0).epsilon(1e-5));
            }
}

TEST_CASE("gemv: against gemv_ref (strided rows, bias, accumulate)") {
    const int64_t n = 37, kk = 129, ldw = 131;
    const std::vector<float> W = random_vector(static_cast<size_t>(n * ldw), 60), x = random_vector(static_cast<size_t>(kk), 61),
                             b = random_vector(static_cast<size_t>(n), 62);
    for (int variant = 0; variant < 3; ++variant) {
        std::vector<float> y = random_vector(static_cast<size_t>(n), 63), ref = y;
        k::gemv(n, kk, W.data(), ldw, x.data(), variant ? b.data() : nullptr, variant == 2, y.data());
        k::gemv_ref(n, kk, W.data(), ldw, x.data(), variant ? b.data() : nullptr, variant == 2, ref.data());
        CHECK(max_abs_diff(y, ref) < 1e-4);
    }
}

TEST_CASE("lstm_cell: against lstm_cell_ref (bias, recurrent product, previous cell state)") {
    const int64_t H = 19;
    for (int variant = 0; variant < 2; ++variant) {
        std::vector<float> gates = random_vector(static_cast<size_t>(4 * H), 70, -3, 3), gref = gates;
        const std::vector<float> bias = random_vector(static_cast<size_t>(4 * H), 71), rec = random_vector(static_cast<size_t>(4 * H), 72),
                                 c_prev = random_vector(static_cast<size_t>(H), 73);
        std::vector<float> c(static_cast<size_t>(H)), h(static_cast<size_t>(H)), cref(static_cast<size_t>(H)), href(static_cast<size_t>(H));
        const float* cp = variant ? c_prev.data() : nullptr;
        k::lstm_cell<float>(H, H, gates.data(), bias.data(), variant ? rec.data() : nullptr, H, cp, c.data(), h.data());
        k::lstm_cell_ref<float>(H, H, gref.data(), bias.data(), variant ? rec.data() : nullptr, H, cp, cref.data(),
                                href.data());
        CHECK(max_abs_diff(gates, gref) < 1e-6);
        CHECK(max_abs_diff(c, cref) < 1e-6);
        CHECK(max_abs_diff(h, href) < 1e-6);
    }
}

// The pipelines below run on two sparse-encoder shapes: heads of 10 columns (the plain q | k | v product,
// then the attention as its own pass) and heads of 64 (whole column groups: each head's q | k | v and
// attention in one chunk, gemm_packed_per_head, as at paper size), the second big enough (window 24,
// feed-forward 1024) for its products to be split across threads, the LSTM's history steps a chunk of
// the feed-forward's job. 3 sequence layers with 2 full encoder layers: LSTM layers 0 and 1 run their
// history steps beside the encoder, layer 2 after it.
inline sparsepose::model::Config pipeline_config(int64_t d_model = 40, int64_t heads = 4, int64_t window = 9,
                                                 int64_t feedforward = 72, int64_t loss_warmup = 8) {
    nlohmann::json j = nlohmann::json::parse(R"({
      "format": "sparsepose-config", "version": 1, "name": "kernels", "seed": 5, "window": 9,
      "model": {"prior": {"d_model": 40, "layers": 2, "heads": 4, "feedforward": 72, "activation": "gelu"},
                "sparse": {"d_model": 40, "layers": 3, "heads": 4, "feedforward": 72, "activation": "gelu"},
                "embedding_dim": 12, "sequence": {"hidden": 20, "layers": 3}}})");
    for (const char* part : {"prior", "sparse"}) {  // the sparse latent is matched to the prior's
        j["model"][part]["d_model"] = d_model;
        j["model"][part]["heads"] = heads;
        j["model"][part]["feedforward"] = feedforward;
    }
    j["window"] = window;
    j["loss"]["warmup"] = loss_warmup;  // the default 8; a config checks it is below the window
    return sparsepose::model::parse_config(j, "test_core_kernels");
}
inline std::vector<sparsepose::model::Config> pipeline_configs() { return {pipeline_config(), pipeline_config(128, 2, 24, 1024)}; }

TEST_CASE("StreamingPipeline on every kernel path equals ReferencePipeline (the training ops) within 1e-5") {
    PathGuard guard;
    for (const sparsepose::model::Config& cfg : pipeline_configs()) {
    sparsepose::model::SequenceModel<float> seq(cfg);
    sparsepose::model::SparseMotionEncoder<float> sparse(cfg);
    const sparsepose::runtime::ModelBundle bundle = sparsepose::runtime::borrow_model_bundle(seq, cfg, &sparse, &cfg);
    for (k::KernelPath path : supported_paths())
        for (int threads : {1, 2}) {
            k::set_kernel_path(path);
            sparsepose::set_num_threads(threads);
            sparsepose::runtime::StreamingPipeline fast(bundle);
            sparsepose::runtime::ReferencePipeline ref(bundle);
            std::vector<float> x(54);
            double worst = 0;
            for (int64_t t = 0; t < 25; ++t) {
                for (int64_t c = 0; c < 54; ++c) x[static_cast<size_t>(c)] = float(0.3 * std::sin(0.05 * double(t * (c + 2))) + 0.01 * c);
                const float* a = fast.step(x.data());
                const float* b = ref.step(x.data());
                for (int64_t j = 0; j < 132; ++j) worst = std::max(worst, std::abs(double(a[j]) - double(b[j])));
            }
            INFO("path=", std::string(k::kernel_path_name(path)), " threads=", threads, " d_model=", cfg.model.sparse.d_model);
            CHECK(worst < 1e-5);
        }
    }
}

TEST_CASE("StreamingPipeline in bf16: close to ReferencePipeline, thread-independent, N streams equal single ones") {
    PathGuard guard;
    for (const sparsepose::model::Config& cfg : pipeline_configs()) {
    INFO("d_model=", cfg.model.sparse.d_model);
    sparsepose::model::SequenceModel<float> seq(cfg);
    sparsepose::model::SparseMotionEncoder<float> sparse(cfg);
    const sparsepose::runtime::ModelBundle bundle = sparsepose::runtime::borrow_model_bundle(seq, cfg, &sparse, &cfg);
    if (!k::cpu_supports_bf16()) {
        CHECK_THROWS_WITH_AS(sparsepose::runtime::StreamingPipeline(bundle, 1, k::Precision::bf16),
                             doctest::Contains("AVX512_BF16"), sparsepose::Error);
        return;
    }
    if (k::cpu_supports(k::KernelPath::avx2)) {  // bf16 on another path: a clear error naming the path
        k::set_kernel_path(k::KernelPath::avx2);
        CHECK_THROWS_WITH_AS(sparsepose::runtime::StreamingPipeline(bundle, 1, k::Precision::bf16),
                             doctest::Contains("--precision bf16"), sparsepose::Error);
    }
    k::set_kernel_path(k::KernelPath::avx512);
    const int64_t N = 3, T = 25;
    std::vector<std::vector<float>> out(2);  // [threads - 1]: every frame's output of stream 0
    sparsepose::runtime::StreamingPipeline multi(bundle, N, k::Precision::bf16);
    double worst_ref = 0, worst_multi = 0;
    for (int threads : {1, 2}) {
        sparsepose::set_num_threads(threads);
        sparsepose::runtime::StreamingPipeline fast(bundle, 1, k::Precision::bf16);
        sparsepose::runtime::ReferencePipeline ref(bundle);
        CHECK(fast.precision() == k::Precision::bf16);
        multi.reset();
        std::vector<float> x(54), xs(static_cast<size_t>(54 * N));
        for (int64_t t = 0; t < T; ++t) {
            for (int64_t c = 0; c < 54; ++c) x[static_cast<size_t>(c)] = float(0.3 * std::sin(0.05 * double(t * (c + 2))) + 0.01 * c);
            for (int64_t n = 0; n < N; ++n)
                for (int64_t c = 0; c < 54; ++c) xs[static_cast<size_t>(n * 54 + c)] = x[static_cast<size_t>(c)] + 0.01f * float(n);
            const float* a = fast.step(x.data());
            const float* b = ref.step(x.data());
            const float* m = multi.step(xs.data());
            for (int64_t j = 0; j < 132; ++j) {
                worst_ref = std::max(worst_ref, std::abs(double(a[j]) - double(b[j])));
                worst_multi = std::max(worst_multi, std::abs(double(a[j]) - double(m[j])));  // stream 0 = the same input
                out[static_cast<size_t>(threads - 1)].push_back(a[j]);
            }
        }
    }
    // bf16 factors carry ~3 digits; the raw 6D outputs of this small random model are O(1): a sanity bound
    // (the measured accuracy on trained models is in docs/tracker.md).
    CHECK(worst_ref < 0.05);
    CHECK(worst_ref > 0.0);
    CHECK(worst_multi == 0.0);   // stream 0 of three equals the single stream, bit for bit
    CHECK(out[0] == out[1]);     // 1 and 2 threads: bit for bit
    }
}

TEST_CASE("StreamingPipeline with N streams per step equals N single-stream pipelines") {
    PathGuard guard;
    for (const sparsepose::model::Config& cfg : pipeline_configs()) {
    sparsepose::model::SequenceModel<float> seq(cfg);
    sparsepose::model::SparseMotionEncoder<float> sparse(cfg);
    const sparsepose::runtime::ModelBundle bundle = sparsepose::runtime::borrow_model_bundle(seq, cfg, &sparse, &cfg);
    const int64_t N = 3;
    for (k::KernelPath path : supported_paths()) {
        k::set_kernel_path(path);
        sparsepose::set_num_threads(2);
        sparsepose::runtime::StreamingPipeline many(bundle, N);
        CHECK(many.streams() == N);
        std::vector<sparsepose::runtime::StreamingPipeline> single;
        for (int64_t n = 0; n < N; ++n) single.emplace_back(bundle);
        std::vector<float> x(static_cast<size_t>(N * 54));
        double worst = 0;
        for (int64_t t = 0; t < 20; ++t) {
            for (int64_t n = 0; n < N; ++n)
                for (int64_t c = 0; c < 54; ++c)
                    x[static_cast<size_t>(n * 54 + c)] = float(0.4 * std::sin(0.07 * double(t * (c + 1)) + double(n)) + 0.02 * c);
            if (t == 11) {  // stream 1 starts again (a cold start beside streams in mid-history)
                many.reset_stream(1);
                single[1].reset();
            }
            const float* y = many.step(x.data());
            for (int64_t n = 0; n < N; ++n) {
                const float* y1 = single[static_cast<size_t>(n)].step(x.data() + n * 54);
                for (int64_t j = 0; j < 132; ++j) worst = std::max(worst, std::abs(double(y[n * 132 + j]) - double(y1[j])));
            }
        }
        INFO("path=", std::string(k::kernel_path_name(path)), " d_model=", cfg.model.sparse.d_model);
        // The AVX paths compute every row with the same microkernel whatever the row count: bit-identical.
        // The portable path is Eigen's GEMM, whose blocking depends on M: float rounding only.
        if (path == k::KernelPath::portable)
            CHECK(worst < 1e-5);
        else
            CHECK(worst == 0.0);
    }
    }
    const sparsepose::model::Config cfg = pipeline_config();
    sparsepose::model::SequenceModel<float> seq(cfg);
    sparsepose::model::SparseMotionEncoder<float> sparse(cfg);
    const sparsepose::runtime::ModelBundle bundle = sparsepose::runtime::borrow_model_bundle(seq, cfg, &sparse, &cfg);
    CHECK_THROWS_WITH_AS(sparsepose::runtime::StreamingPipeline(bundle, 0), doctest::Contains("streams must be in 1 .. 4096"),
                         sparsepose::Error);
}

// The LSTM's windows in flight (runtime/streaming_lstm.hpp) carry state from frame to frame, unlike the
// plain order they replace: a paused stream must keep its windows as they were, a reset one must start them
// again. Each stream against its own ReferencePipeline (the training ops, one window at a time from zero
// state) over more than three windows, every kernel path, 1 and 2 threads.
TEST_CASE("StreamingPipeline's LSTM windows in flight: pauses, resets and cold starts beside warm streams") {
    PathGuard guard;
    for (const sparsepose::model::Config& cfg : pipeline_configs()) {
    sparsepose::model::SequenceModel<float> seq(cfg);
    sparsepose::model::SparseMotionEncoder<float> sparse(cfg);
    const sparsepose::runtime::ModelBundle bundle = sparsepose::runtime::borrow_model_bundle(seq, cfg, &sparse, &cfg);
    const int64_t N = 3, S = bundle.sequence_window(), T = 3 * S + 7;
    REQUIRE(S >= 2);
    for (k::KernelPath path : supported_paths())
        for (int threads : {1, 2}) {
            k::set_kernel_path(path);
            sparsepose::set_num_threads(threads);
            sparsepose::runtime::StreamingPipeline many(bundle, N);
            std::vector<sparsepose::runtime::ReferencePipeline> ref;
            for (int64_t n = 0; n < N; ++n) ref.emplace_back(bundle);
            std::vector<float> x(static_cast<size_t>(N * 54));
            std::vector<uint8_t> active(static_cast<size_t>(N), 1);
            double worst = 0;
            int64_t compared = 0;
            for (int64_t t = 0; t < T; ++t) {
                for (int64_t n = 0; n < N; ++n)
                    for (int64_t c = 0; c < 54; ++c)
                        x[static_cast<size_t>(n * 54 + c)] = float(0.4 * std::sin(0.09 * double(t * (c + 1)) + 1.3 * double(n)) + 0.02 * c);
                // stream 1 pauses for S + 2 steps (longer than a window) from step S; stream 2 starts again at
                // step 2 S + 1 (a cold start while the others are warm) and stream 0 at step 5 (early in its
                // first window)
                active[1] = uint8_t(t < S || t >= 2 * S + 2);
                if (t == 5) {
                    many.reset_stream(0);
                    ref[0].reset();
                }
                if (t == 2 * S + 1) {
                    many.reset_stream(2);
                    ref[2].reset();
                }
                const float* y = many.step(x.data(), active.data());
                for (int64_t n = 0; n < N; ++n) {
                    if (!active[static_cast<size_t>(n)]) continue;
                    const float* want = ref[static_cast<size_t>(n)].step(x.data() + n * 54);
                    for (int64_t j = 0; j < 132; ++j) worst = std::max(worst, std::abs(double(y[n * 132 + j]) - double(want[j])));
                    ++compared;
                }
            }
            INFO("path=", std::string(k::kernel_path_name(path)), " threads=", threads, " d_model=", cfg.model.sparse.d_model);
            CHECK(compared == N * T - (S + 2));
            CHECK(many.frames_seen(1) == T - (S + 2));
            CHECK(worst < 1e-5);
        }
    }
}

// The windows in flight at the smallest sequence windows a config allows: S = 2 keeps only the fresh window
// (no slot filled on a first frame), S = 3 fills one slot on a stream's first frame, S = 4 two. The
// sparse encoder keeps its own window (9). Two streams, the second restarted while the first runs, against
// ReferencePipeline (the training ops, one window at a time).
TEST_CASE("StreamingPipeline's LSTM at sequence windows 2, 3 and 4 equals ReferencePipeline") {
    PathGuard guard;
    const sparsepose::model::Config sparse_cfg = pipeline_config();
    sparsepose::model::SparseMotionEncoder<float> sparse(sparse_cfg);
    for (int64_t S : {2, 3, 4}) {
        sparsepose::model::Config cfg = pipeline_config(40, 4, S, 72, 0);
        sparsepose::model::SequenceModel<float> seq(cfg);
        const sparsepose::runtime::ModelBundle bundle =
            sparsepose::runtime::borrow_model_bundle(seq, cfg, &sparse, &sparse_cfg);
        REQUIRE(bundle.sequence_window() == S);
        for (k::KernelPath path : supported_paths())
            for (int threads : {1, 2}) {
                k::set_kernel_path(path);
                sparsepose::set_num_threads(threads);
                sparsepose::runtime::StreamingPipeline many(bundle, 2);
                std::vector<sparsepose::runtime::ReferencePipeline> ref{sparsepose::runtime::ReferencePipeline(bundle),
                                                                        sparsepose::runtime::ReferencePipeline(bundle)};
                std::vector<float> x(2 * 54);
                double worst = 0;
                for (int64_t t = 0; t < 14; ++t) {
                    for (int64_t j = 0; j < 2 * 54; ++j)
                        x[static_cast<size_t>(j)] = float(0.35 * std::cos(0.11 * double(t * (j % 54 + 1)) + double(j / 54)) + 0.01 * (j % 54));
                    if (t == 6) {  // stream 1 starts again beside the running stream 0
                        many.reset_stream(1);
                        ref[1].reset();
                    }
                    const float* y = many.step(x.data());
                    for (int64_t n = 0; n < 2; ++n) {
                        const float* want = ref[static_cast<size_t>(n)].step(x.data() + n * 54);
                        for (int64_t j = 0; j < 132; ++j)
                            worst = std::max(worst, std::abs(double(y[n * 132 + j]) - double(want[j])));
                    }
                }
                INFO("S=", S, " path=", std::string(k::kernel_path_name(path)), " threads=", threads);
                CHECK(many.frames_seen(0) == 14);
                CHECK(many.frames_seen(1) == 8);
                CHECK(worst < 1e-5);
            }
    }
}

}  // namespace test_core_kernels
