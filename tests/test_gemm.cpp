// sparsepose::gemm against its oracle gemm_ref (the plain triple loop in gemm.hpp), and thread control.
// Expected numbers: gemm_ref computed in the same test (in double for the float cases), the bit pattern of
// the 1-thread result for the 2-thread checks, and hand-worked values for the tiny cases.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <string>
#include <vector>

#include <sparsepose/core/gemm.hpp>
#include <sparsepose/core/rng.hpp>
#include "test_util.hpp"

namespace test_gemm {
using namespace sparsepose_test;

using namespace sparsepose;

namespace {

// Restores the thread setting when a test ends.
struct ThreadsGuard {
    int saved = num_threads();
    ~ThreadsGuard() { set_num_threads(saved); }
};

// One GEMM problem with padded storage: every leading dimension is `pad` larger than it must be, and the
// padding of C holds a sentinel that gemm must leave alone.
template <class T>
struct Problem {
    bool ta, tb;
    int64_t M, N, K, lda, ldb, ldc;
    std::vector<T> A, B, C;
    static constexpr T kSentinel = T(12345.5);

    Problem(bool ta_, bool tb_, int64_t M_, int64_t N_, int64_t K_, int64_t pad, uint64_t seed)
        : ta(ta_), tb(tb_), M(M_), N(N_), K(K_) {
        lda = (ta ? M : K) + pad;
        ldb = (tb ? K : N) + pad;
        ldc = N + pad;
        Rng rng(seed);
        A.resize(size_t(std::max<int64_t>((ta ? K : M) * lda, 1)));
        B.resize(size_t(std::max<int64_t>((tb ? N : K) * ldb, 1)));
        C.resize(size_t(std::max<int64_t>(M * ldc, 1)));
        for (auto& v : A) v = T(rng.uniform(-1, 1));
        for (auto& v : B) v = T(rng.uniform(-1, 1));
        for (int64_t i = 0; i < M; ++i)
            for (int64_t j = 0; j < ldc; ++j) C[size_t(i * ldc + j)] = j < N ? T(rng.uniform(-1, 1)) : kSentinel;
    }
    void run(T alpha, T beta, std::vector<T>& out) const {
        out = C;
        gemm<T>(ta, tb, M, N, K, alpha, A.data(), lda, B.data(), ldb, beta, out.data(), ldc);
    }
    // The oracle, in double whatever T is.
    std::vector<double> reference(double alpha, double beta) const {
        std::vector<double> a(A.begin(), A.end()), b(B.begin(), B.end()), c(C.begin(), C.end());
        gemm_ref<double>(ta, tb, M, N, K, alpha, a.data(), lda, b.data(), ldb, beta, c.data(), ldc);
        return c;
    }
};

// max |got - want| / (1 + |want|) over C, and whether the padding kept its sentinel.
template <class T>
double compare(const Problem<T>& p, const std::vector<T>& got, const std::vector<double>& want, bool& padding_ok) {
    double worst = 0;
    padding_ok = true;
    for (int64_t i = 0; i < p.M; ++i)
        for (int64_t j = 0; j < p.ldc; ++j) {
            const size_t k = size_t(i * p.ldc + j);
            if (j >= p.N) {
                if (got[k] != Problem<T>::kSentinel) padding_ok = false;
                continue;
            }
            const double d = std::fabs(double(got[k]) - want[k]) / (1.0 + std::fabs(want[k]));
            worst = std::isnan(d) ? std::numeric_limits<double>::infinity() : std::max(worst, d);
        }
    return worst;
}

struct Dims {
    int64_t M, N, K;
};

// Shapes around every switch in gemm: tiny (coefficient path), one row / one column (GEMV), the serial
// threshold (M*N*K around 2^19), column panels with a ragged last one, row panels (narrow C), and K
// larger than Eigen's depth blocking (kc), so several depth panels are accumulated.
const std::vector<Dims> kShapes = {
    {1, 1, 1},      {3, 4, 5},     {2, 7, 9},      {1, 37, 23},   {29, 1, 31},   {1, 300, 900},
    {900, 1, 300},  {8, 16, 2047}, {64, 64, 127},  {64, 64, 128}, {61, 67, 129}, {61, 70, 129},
    {13, 160, 700}, {300, 9, 200}, {77, 23, 1500}, {17, 17, 1},   {33, 250, 64},
};

}  // namespace

TEST_CASE("gemm matches gemm_ref for every transpose, padded strides, alpha and beta (double)") {
    ThreadsGuard guard;
    for (int threads : {1, 2}) {
        set_num_threads(threads);
        uint64_t seed = 1;
        for (const Dims& d : kShapes)
            for (bool ta : {false, true})
                for (bool tb : {false, true})
                    for (double beta : {0.0, 1.0, -0.75}) {
                        Problem<double> p(ta, tb, d.M, d.N, d.K, 3, seed++);
                        std::vector<double> got;
                        p.run(0.5, beta, got);
                        bool padding_ok = false;
                        const double err = compare(p, got, p.reference(0.5, beta), padding_ok);
                        INFO("threads=", threads, " M=", d.M, " N=", d.N, " K=", d.K, " ta=", ta, " tb=", tb,
                             " beta=", beta);
                        // Summation order differs from the loop: rounding is ~K * eps = 1e-13 at K = 2047.
                        CHECK(err < 1e-12);
                        CHECK(padding_ok);
                    }
    }
}

TEST_CASE("gemm matches gemm_ref in float within float rounding") {
    ThreadsGuard guard;
    set_num_threads(2);
    uint64_t seed = 100;
    for (const Dims& d : kShapes)
        for (bool ta : {false, true})
            for (bool tb : {false, true}) {
                Problem<float> p(ta, tb, d.M, d.N, d.K, 1, seed++);
                std::vector<float> got;
                p.run(1.0f, 0.5f, got);
                bool padding_ok = false;
                const double err = compare(p, got, p.reference(1.0, 0.5), padding_ok);
                INFO("M=", d.M, " N=", d.N, " K=", d.K, " ta=", ta, " tb=", tb);
                // |terms| <= 1, so the float sum of K products is off by at most ~K * 2^-24 (~1.2e-4 at 2047);
                // sqrt(K)-like in practice.
                CHECK(err < 2e-6 * std::sqrt(double(d.K)) + 1e-6);
                CHECK(padding_ok);
            }
}

TEST_CASE("gemm in float on every kernel path (avx512: the panel microkernels) against gemm_ref") {
    // On the avx512 path float products of >= 2 rows and >= 16 columns run on kernels/panel_kernels.hpp
    // (op(B) packed per call, alpha folded into it, a transposed op(A) packed in row blocks); the other
    // paths use Eigen. Shapes around the microkernel's edges: row blocks of 1-6 rows (M = 2, 7, 61),
    // partial panels and column groups (N = 16, 17, 70, 130), depth blocks of 256 (K = 1, 255, 257, 600),
    // and the models' training shapes at reduced depth.
    ThreadsGuard threads_guard;
    const kernels::KernelPath saved = kernels::kernel_path();
    const std::vector<Dims> shapes = {{2, 16, 1},    {7, 17, 255}, {61, 70, 257}, {13, 130, 600},
                                      {120, 64, 96}, {6, 512, 33}, {200, 96, 300}};
    uint64_t seed = 900;
    for (kernels::KernelPath path : {kernels::KernelPath::avx512, kernels::KernelPath::avx2, kernels::KernelPath::portable}) {
        if (!kernels::cpu_supports(path)) continue;
        kernels::set_kernel_path(path);
        for (int threads : {1, 2}) {
            set_num_threads(threads);
            for (const Dims& d : shapes)
                for (bool ta : {false, true})
                    for (bool tb : {false, true})
                        for (const auto& ab : std::vector<std::pair<float, float>>{{1.0f, 0.0f}, {1.0f, 1.0f}, {0.37f, -1.5f}}) {
                            Problem<float> p(ta, tb, d.M, d.N, d.K, 3, seed++);
                            std::vector<float> got;
                            if (ab.second == 0.0f) {  // beta == 0 must ignore C: poison it (not the padding)
                                Problem<float> q = p;
                                for (int64_t i = 0; i < q.M; ++i)
                                    for (int64_t j = 0; j < q.N; ++j) q.C[size_t(i * q.ldc + j)] = std::nanf("");
                                q.run(ab.first, ab.second, got);
                            } else {
                                p.run(ab.first, ab.second, got);
                            }
                            bool padding_ok = false;
                            const double err = compare(p, got, p.reference(ab.first, ab.second), padding_ok);
                            INFO("path=", std::string(kernels::kernel_path_name(path)), " threads=", threads, " M=", d.M,
                                 " N=", d.N, " K=", d.K, " ta=", ta, " tb=", tb, " alpha=", ab.first, " beta=", ab.second);
                            CHECK(err < 2e-6 * std::sqrt(double(d.K)) + 1e-6);
                            CHECK(padding_ok);
                        }
        }
    }
    kernels::set_kernel_path(saved);
}

TEST_CASE("gemm_nt_bias (a linear layer's forward) against gemm_ref plus the bias, on every kernel path") {
    const kernels::KernelPath saved = kernels::kernel_path();
    uint64_t seed = 1300;
    for (kernels::KernelPath path : {kernels::KernelPath::avx512, kernels::KernelPath::avx2, kernels::KernelPath::portable}) {
        if (!kernels::cpu_supports(path)) continue;
        kernels::set_kernel_path(path);
        for (const Dims& d : std::vector<Dims>{{1, 40, 9}, {5, 8, 3}, {61, 130, 300}, {64, 512, 64}})
            for (bool with_bias : {false, true}) {
                Problem<float> p(false, true, d.M, d.N, d.K, 2, seed++);
                Rng rng(seed);
                std::vector<float> bias(size_t(d.N));
                for (float& b : bias) b = float(rng.uniform(-1, 1));
                std::vector<float> got = p.C;
                for (int64_t i = 0; i < d.M; ++i)  // C's old values must be ignored
                    for (int64_t j = 0; j < d.N; ++j) got[size_t(i * p.ldc + j)] = std::nanf("");
                gemm_nt_bias<float>(d.M, d.N, d.K, p.A.data(), p.lda, p.B.data(), p.ldb, with_bias ? bias.data() : nullptr,
                                    got.data(), p.ldc);
                std::vector<double> want = p.reference(1.0, 0.0);
                if (with_bias)
                    for (int64_t i = 0; i < d.M; ++i)
                        for (int64_t j = 0; j < d.N; ++j) want[size_t(i * p.ldc + j)] += bias[size_t(j)];
                bool padding_ok = false;
                INFO("path=", std::string(kernels::kernel_path_name(path)), " M=", d.M, " N=", d.N, " K=", d.K,
                     " bias=", with_bias);
                CHECK(compare(p, got, want, padding_ok) < 2e-6 * std::sqrt(double(d.K)) + 1e-6);
                CHECK(padding_ok);
            }
    }
    kernels::set_kernel_path(saved);
}

TEST_CASE("gemm: 1 and 2 threads give bit-identical results (the split never changes a dot product)") {
    ThreadsGuard guard;
    // The models' shapes (61-row per-frame products, a linear layer's transposed weight, a weight gradient
    // with trans_a) and a few ragged ones; each is above the serial threshold, so 2 threads really split.
    const std::vector<Dims> shapes = {{61, 512, 512}, {61, 1024, 512}, {64, 512, 118}, {61, 70, 129},
                                      {300, 9, 200},  {13, 160, 700},  {128, 96, 61},  {1, 2048, 512}};
    uint64_t seed = 500;
    for (const Dims& d : shapes)
        for (bool ta : {false, true})
            for (bool tb : {false, true}) {
                INFO("M=", d.M, " N=", d.N, " K=", d.K, " ta=", ta, " tb=", tb);
                // The plan must cut these into panels, or the test below proves nothing.
                CHECK(detail::gemm_plan(d.M, d.N, d.K).panels >= 2);
                Problem<float> p(ta, tb, d.M, d.N, d.K, 0, seed++);
                std::vector<float> one, two;
                set_num_threads(1);
                p.run(1.0f, 1.0f, one);
                set_num_threads(2);
                p.run(1.0f, 1.0f, two);
                CHECK(std::memcmp(one.data(), two.data(), one.size() * sizeof(float)) == 0);
            }
}

TEST_CASE("gemm_plan: one panel below the threshold, column or row panels above it, from the shape alone") {
    CHECK(detail::gemm_plan(8, 8, 8).panels == 1);  // 512 multiply-adds: a fork/join would cost more
    CHECK(detail::gemm_plan(64, 64, 127).panels == 1);  // just below 2^19
    CHECK(detail::gemm_plan(64, 64, 128).panels == 2);
    // 61-row products: two column panels (A, the shared operand, is the small one), 64-byte multiples.
    const detail::GemmPlan wide = detail::gemm_plan(61, 512, 512);
    CHECK(wide.panels == 2);
    CHECK(wide.by_columns);
    CHECK(wide.step == 256);
    const detail::GemmPlan ragged = detail::gemm_plan(13, 160, 700);
    CHECK(ragged.by_columns);
    CHECK(ragged.panels == 2);
    CHECK(ragged.step == 80);  // ceil(160 / 2), a multiple of 16
    // C too narrow for two 64-column panels: row panels, multiples of 8 rows.
    const detail::GemmPlan narrow = detail::gemm_plan(61, 70, 129);
    CHECK_FALSE(narrow.by_columns);
    CHECK(narrow.panels == 2);
    CHECK(narrow.step == 32);
    // Tall products share B instead: row panels.
    const detail::GemmPlan tall = detail::gemm_plan(4096, 9, 512);
    CHECK_FALSE(tall.by_columns);
    CHECK(tall.panels == 2);
    // Training-size products get more panels (for machines with more cores).
    const detail::GemmPlan big = detail::gemm_plan(1952, 1024, 512);
    CHECK_FALSE(big.by_columns);
    CHECK(big.panels == detail::kGemmLargePanels);
    CHECK(big.step == 488);
    // Neither dimension can be cut: one panel however large K is.
    CHECK(detail::gemm_plan(15, 31, 100000).panels == 1);
}

TEST_CASE("gemm: beta == 0 ignores NaN in C, K == 0 and alpha == 0 only scale C, empty C is a no-op") {
    // Hand-worked: [1 2; 3 4] * [5; 6] = [17; 39].
    const double A[4] = {1, 2, 3, 4}, B[2] = {5, 6};
    double C[2] = {std::nan(""), std::nan("")};
    gemm<double>(false, false, 2, 1, 2, 1.0, A, 2, B, 1, 0.0, C, 1);
    CHECK(C[0] == 17.0);
    CHECK(C[1] == 39.0);
    // Same with beta = 2 on the previous result and alpha = -1: 2*17 - 17 = 17, 2*39 - 39 = 39.
    gemm<double>(false, false, 2, 1, 2, -1.0, A, 2, B, 1, 2.0, C, 1);
    CHECK(C[0] == 17.0);
    CHECK(C[1] == 39.0);
    // K == 0: C = beta * C (nullptr operands are fine, nothing is read).
    gemm<double>(false, false, 2, 1, 0, 1.0, nullptr, 1, nullptr, 1, 0.5, C, 1);
    CHECK(C[0] == 8.5);
    // alpha == 0 with beta == 0 clears C, even NaN.
    C[0] = std::nan("");
    gemm<double>(false, false, 2, 1, 2, 0.0, A, 2, B, 1, 0.0, C, 1);
    CHECK(C[0] == 0.0);
    CHECK(C[1] == 0.0);
    // M == 0: nothing happens, nothing is read.
    gemm<double>(false, false, 0, 1, 2, 1.0, nullptr, 2, nullptr, 1, 0.0, nullptr, 1);
    // Empty tensors as matmul passes them (leading dimension = K = 0): [2, 0] x [0, 1] zeroes C.
    C[0] = 5;
    gemm<double>(false, false, 2, 1, 0, 1.0, nullptr, 0, nullptr, 1, 0.0, C, 1);
    CHECK(C[0] == 0.0);
}

TEST_CASE("gemm: bad sizes raise sparsepose::Error naming gemm and the values") {
    std::vector<float> a(64), b(64), c(64);
    std::string e = error_of([&] { gemm<float>(false, false, -1, 2, 2, 1, a.data(), 2, b.data(), 2, 0, c.data(), 2); });
    CHECK(e.find("gemm: negative size M=-1") != std::string::npos);
    e = error_of([&] { gemm<float>(false, false, 4, 4, 4, 1, a.data(), 3, b.data(), 4, 0, c.data(), 4); });
    CHECK(e.find("gemm: leading dimension too small") != std::string::npos);
    CHECK(e.find("lda=3 (needs >= 4)") != std::string::npos);
    e = error_of([&] { gemm<float>(true, false, 2, 4, 4, 1, a.data(), 1, b.data(), 4, 0, c.data(), 4); });
    CHECK(e.find("lda=1 (needs >= 2)") != std::string::npos);  // trans_a: A is [K, M]
    e = error_of([&] { gemm<float>(false, true, 2, 4, 3, 1, a.data(), 3, b.data(), 2, 0, c.data(), 4); });
    CHECK(e.find("ldb=2 (needs >= 3)") != std::string::npos);  // trans_b: B is [N, K]
    e = error_of([&] { gemm<float>(false, false, 2, 4, 3, 1, a.data(), 3, b.data(), 4, 0, c.data(), 3); });
    CHECK(e.find("ldc=3 (needs >= 4)") != std::string::npos);
    e = error_of([&] { gemm<float>(false, false, 2, 2, 2, 1, nullptr, 2, b.data(), 2, 0, c.data(), 2); });
    CHECK(e.find("gemm: null pointer") != std::string::npos);
}

TEST_CASE("gemm inside an existing parallel region runs serially with the same result") {
    ThreadsGuard guard;
    set_num_threads(2);
    Problem<float> p(false, true, 61, 256, 128, 0, 77);
    std::vector<float> outside;
    p.run(1.0f, 0.0f, outside);
    std::vector<std::vector<float>> inside(2, p.C);
#ifdef _OPENMP
#pragma omp parallel num_threads(2)
#endif
    {
#ifdef _OPENMP
        const int t = omp_get_thread_num();
#else
        const int t = 0;
#endif
        if (t < 2)
            gemm<float>(p.ta, p.tb, p.M, p.N, p.K, 1.0f, p.A.data(), p.lda, p.B.data(), p.ldb, 0.0f,
                        inside[size_t(t)].data(), p.ldc);
    }
    CHECK(std::memcmp(outside.data(), inside[0].data(), outside.size() * sizeof(float)) == 0);
    if (openmp_enabled()) CHECK(std::memcmp(outside.data(), inside[1].data(), outside.size() * sizeof(float)) == 0);
}

TEST_CASE("set_num_threads drives OpenMP and Eigen, and the environment is parsed strictly") {
    ThreadsGuard guard;
    set_num_threads(1);
    CHECK(num_threads() == 1);
    CHECK(Eigen::nbThreads() == 1);
    set_num_threads(2);
    CHECK(num_threads() == (openmp_enabled() ? 2 : 1));
    CHECK(Eigen::nbThreads() == num_threads());
#ifdef _OPENMP
    CHECK(omp_get_max_threads() == 2);
#endif
    set_num_threads(0);  // clamped
    CHECK(num_threads() == 1);

    CHECK(detail::parse_thread_count("SPARSEPOSE_NUM_THREADS", "3") == 3);
    CHECK(detail::parse_thread_count("SPARSEPOSE_NUM_THREADS", " 2 ") == 2);
    CHECK(detail::parse_thread_count("OMP_NUM_THREADS", "4,2") == 4);  // OpenMP's per-level list
    for (const char* bad : {"0", "-1", "two", "2x", "", "99999"}) {
        INFO("value '", bad, "'");
        CHECK(error_of([&] { detail::parse_thread_count("SPARSEPOSE_NUM_THREADS", bad); })
                  .find("environment variable SPARSEPOSE_NUM_THREADS='") != std::string::npos);
    }
    CHECK(error_of([&] { detail::parse_thread_count("SPARSEPOSE_NUM_THREADS", "4,2"); }).find("not a thread count") !=
          std::string::npos);
}
}  // namespace test_gemm
