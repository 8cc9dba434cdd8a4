#pragma once
// GEMM: C = alpha * op(A) * op(B) + beta * C, all row-major.
//
// Shapes:  op(A): [M, K]   op(B): [K, N]   C: [M, N]
//          A is stored [M, K] (lda >= K) or, when trans_a, [K, M] (lda >= M); likewise B ([K, N] / [N, K]).
//          C is stored [M, N] with ldc >= N.
// gemm_ref is the plain triple loop (the test oracle and what a student reads);
// gemm is the fast path. float products on a CPU with AVX-512 (the kernel path kernels::kernel_path(), chosen
// at run time by cpuid, forced by SPARSEPOSE_KERNEL) run on the runtime's panel microkernels
// (kernels/panel_kernels.hpp), op(B) packed per call: every product of training (the linear layers'
// forward and both backward products, attention, the LSTM's) and of the tracker goes through the same
// kernels. Measured with bench_gemm on the 2-core Zen 5 machine (2026-12-24, idle), the prior's
// (1952 x 512)(512 x 1536) product: 216 GFLOP/s on 1 thread (93 % of the FMA peak) against Eigen's 155 (67 %).
// Everything else (double, the avx2 and portable paths, one-row or narrower-than-16-column products) is
// Eigen's blocked serial kernel, split across threads by us (see below): on an AVX2-only CPU Eigen's own
// kernel beats our one-panel AVX2 microkernel (bench/README.md).
// Contract: C must not alias A or B. beta == 0 ignores C's old contents (NaN in C does not propagate).
// Bad sizes (negative dims, a leading dimension smaller than the row it strides over, null pointers with
// non-zero sizes) raise sparsepose::Error naming "gemm" and the values.
//
// Threading of the microkernel path: one OpenMP region packs op(B) (panels split across the threads), then
// runs column groups of 64 columns (cut into row-block ranges too when there are fewer than two groups per
// thread); each C element is computed by one microtile whichever thread runs it, so results are
// bit-identical for any thread count there as well.
//
// Threading of the Eigen path (docs/design.md, Threads). Eigen alone gains nothing from a second thread on the models' 61-row
// products, so gemm splits the work itself. The product is cut into PANELS, column panels of C (widths a
// multiple of 16 elements: whole 64-byte lines of float) or row panels when A is the larger operand, and
// each panel is one SERIAL Eigen product. The panels depend only on the shape (M, N, K), never on the
// thread count; one OpenMP region hands each thread a contiguous range of panels, and one thread simply
// runs them all in turn. So every element of C is computed by the very same kernel calls whatever the
// thread count: results are bit-identical for 1, 2 or more threads (tests/test_gemm.cpp checks this).
// (Splitting one Eigen call's columns across threads would not be: Eigen's row blocking mc, and with it
// which micro-kernel handles an element, depends on the width it is given.) Products below
// kGemmParallelMinWork multiply-adds are one panel; gemm is serial then, when num_threads() == 1, and
// inside an existing parallel region.
#include <algorithm>
#include <cstdint>

#include <type_traits>
#include <vector>

#include "error.hpp"
#include "kernels/panel_kernels.hpp"
#include "parallel.hpp"
#include "tensor.hpp"

namespace sparsepose {

template <class T>
void gemm_ref(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, T alpha, const T* A, int64_t lda,
              const T* B, int64_t ldb, T beta, T* C, int64_t ldc) {
    for (int64_t i = 0; i < M; ++i)
        for (int64_t j = 0; j < N; ++j) {
            T acc = 0;
            for (int64_t k = 0; k < K; ++k) {
                T a = trans_a ? A[k * lda + i] : A[i * lda + k];
                T b = trans_b ? B[j * ldb + k] : B[k * ldb + j];
                acc += a * b;
            }
            T& c = C[i * ldc + j];
            c = alpha * acc + (beta == T(0) ? T(0) : beta * c);
        }
}

namespace detail {

// Below this many multiply-adds (M*N*K) a product is one panel (serial): it takes under ~7 us on one core,
// a fork/join costs 1-2 us even with warm threads, and cutting it would cost one thread up to 25 % more
// (smaller panels, operands packed twice; measured on the 2-core machine).
inline constexpr double kGemmParallelMinWork = double(1 << 19);
// From this many multiply-adds on, a product is cut into kGemmLargePanels panels instead of 2 (more threads
// than 2 can then share it; on 2 cores each thread runs half of them).
inline constexpr double kGemmLargeWork = double(1 << 27);
inline constexpr int64_t kGemmLargePanels = 4;
// Column panels are multiples of kGemmColGrain elements (64 bytes of float), row panels of kGemmRowGrain;
// no panel is cut narrower than kGemmMinPanelCols columns or kGemmMinPanelRows rows.
inline constexpr int64_t kGemmColGrain = 16;
inline constexpr int64_t kGemmRowGrain = 8;
inline constexpr int64_t kGemmMinPanelCols = 64;
inline constexpr int64_t kGemmMinPanelRows = 16;

template <class T>
using StridedMap = Eigen::Map<RowMatrix<T>, Eigen::Unaligned, Eigen::OuterStride<>>;
template <class T>
using ConstStridedMap = Eigen::Map<const RowMatrix<T>, Eigen::Unaligned, Eigen::OuterStride<>>;

inline void gemm_check(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, const void* A, int64_t lda,
                       const void* B, int64_t ldb, const void* C, int64_t ldc) {
    if (M < 0 || N < 0 || K < 0) fail("gemm: negative size M=", M, " N=", N, " K=", K);
    const int64_t a_row = trans_a ? M : K, b_row = trans_b ? K : N;
    if (lda < a_row || ldb < b_row || ldc < N)
        fail("gemm: leading dimension too small: M=", M, " N=", N, " K=", K, " trans_a=", trans_a,
             " trans_b=", trans_b, " lda=", lda, " (needs >= ", a_row, ") ldb=", ldb, " (needs >= ", b_row,
             ") ldc=", ldc, " (needs >= ", N, ")");
    if ((M > 0 && N > 0 && C == nullptr) || (M > 0 && N > 0 && K > 0 && (A == nullptr || B == nullptr)))
        fail("gemm: null pointer for a non-empty operand: M=", M, " N=", N, " K=", K);
}

// C[:, :] = beta * C (beta == 0 assigns zeros, so old NaNs do not propagate).
template <class T>
void gemm_scale_c(int64_t M, int64_t N, T beta, T* C, int64_t ldc) {
    if (beta == T(1)) return;
    if (ldc == N) {  // contiguous: one flat pass
        Eigen::Map<Eigen::Array<T, Eigen::Dynamic, 1>> flat(C, M * N);
        if (beta == T(0))
            flat.setZero();
        else
            flat *= beta;
        return;
    }
    StridedMap<T> c(C, M, N, Eigen::OuterStride<>(ldc));
    if (beta == T(0))
        c.setZero();
    else
        c *= beta;
}

#if EIGEN_WORLD_VERSION == 3 && EIGEN_MAJOR_VERSION == 4
// Eigen 3.4's serial GEMM driver, called directly: the public `c.noalias() += a * b` would hand the product
// to Eigen's own parallelizer whenever Eigen::nbThreads() > 1 outside a parallel region, with a different
// depth blocking (so different rounding) than the serial one. Row-major C [m, n] is computed as the
// column-major product C^T [n, m] = op(B)^T [n, K] * op(A)^T [K, m], as Eigen itself does.
template <class T, int LhsOrder, int RhsOrder>
void eigen_serial_gemm(int64_t m, int64_t n, int64_t K, T alpha, const T* A, int64_t lda, const T* B, int64_t ldb,
                       T* C, int64_t ldc) {
    using Index = Eigen::Index;
    using Product = Eigen::internal::general_matrix_matrix_product<Index, T, LhsOrder, false, T, RhsOrder, false,
                                                                   Eigen::ColMajor, 1>;
    Eigen::internal::gemm_blocking_space<Eigen::ColMajor, T, T, Eigen::Dynamic, Eigen::Dynamic, Eigen::Dynamic, 1,
                                         false>
        blocking(n, m, K, 1, true);
    Product::run(n, m, K, B, ldb, A, lda, C, 1, ldc, alpha, blocking, nullptr);
}
#endif

// Which serial kernel a product uses. Decided once from the WHOLE product and used for every block of it,
// so a thread's block never takes a different kernel (and rounding) than the unsplit product would.
enum class GemmKernel {
    blocked,  // Eigen's packed GEBP kernel (driver called directly, never threaded by Eigen)
    product,  // Eigen's public product: GEMV when C is one row or one column, coefficient loop when tiny
};
inline GemmKernel gemm_kernel(int64_t M, int64_t N, int64_t K) {
#if EIGEN_WORLD_VERSION == 3 && EIGEN_MAJOR_VERSION == 4
    // Eigen's own dispatch: a single row or column goes to GEMV (never threaded by Eigen), and
    // rows + cols + depth < 20 to the coefficient-based loop.
    if (M == 1 || N == 1 || M + N + K < 20) return GemmKernel::product;
    return GemmKernel::blocked;
#else
    (void)M, (void)N, (void)K;
    return GemmKernel::product;
#endif
}

// One serial block: C[0:m, 0:n] = alpha * op(A)[0:m, :] * op(B)[:, 0:n] + beta * C (pointers already offset).
template <class T>
void gemm_serial(GemmKernel kernel, bool trans_a, bool trans_b, int64_t m, int64_t n, int64_t K, T alpha,
                 const T* A, int64_t lda, const T* B, int64_t ldb, T beta, T* C, int64_t ldc) {
    gemm_scale_c(m, n, beta, C, ldc);
#if EIGEN_WORLD_VERSION == 3 && EIGEN_MAJOR_VERSION == 4
    if (kernel == GemmKernel::blocked) {
        // op(B)^T is B itself when trans_b (B stored [n, K] row-major), else B read column-major.
        // op(A)^T is A itself when trans_a (A stored [K, m] row-major), else A read column-major.
        if (!trans_b && !trans_a)
            eigen_serial_gemm<T, Eigen::ColMajor, Eigen::ColMajor>(m, n, K, alpha, A, lda, B, ldb, C, ldc);
        else if (!trans_b && trans_a)
            eigen_serial_gemm<T, Eigen::ColMajor, Eigen::RowMajor>(m, n, K, alpha, A, lda, B, ldb, C, ldc);
        else if (trans_b && !trans_a)
            eigen_serial_gemm<T, Eigen::RowMajor, Eigen::ColMajor>(m, n, K, alpha, A, lda, B, ldb, C, ldc);
        else
            eigen_serial_gemm<T, Eigen::RowMajor, Eigen::RowMajor>(m, n, K, alpha, A, lda, B, ldb, C, ldc);
        return;
    }
#else
    (void)kernel;
#endif
    // Eigen's public product. With Eigen 3.4 this path only sees GEMV and tiny shapes, which Eigen never
    // threads; with other Eigen versions it is the portable fallback for everything.
    using Eigen::OuterStride;
    StridedMap<T> c(C, m, n, OuterStride<>(ldc));
    auto run = [&](const auto& a) {
        if (!trans_b)
            c.noalias() += alpha * (a * ConstStridedMap<T>(B, K, n, OuterStride<>(ldb)));
        else
            c.noalias() += alpha * (a * ConstStridedMap<T>(B, n, K, OuterStride<>(ldb)).transpose());
    };
    if (!trans_a)
        run(ConstStridedMap<T>(A, m, K, OuterStride<>(lda)));
    else
        run(ConstStridedMap<T>(A, K, m, OuterStride<>(lda)).transpose());
}

// How gemm cuts one product into panels. A function of the shape only (see the top of this file).
struct GemmPlan {
    int64_t panels = 1;      // number of panels
    bool by_columns = true;  // column panels of C (else row panels)
    int64_t step = 0;        // width (columns) or height (rows) of every panel but the last
};

inline GemmPlan gemm_plan(int64_t M, int64_t N, int64_t K) {
    GemmPlan p;
    p.step = N;
    const double work = double(M) * double(N) * double(K);
    if (work < kGemmParallelMinWork) return p;
    // Each panel re-packs the operand it shares with the others: column panels share A ([M, K]), row panels
    // share B ([K, N]). Share the smaller one, if the other dimension can be cut at all.
    const bool cols_possible = N >= 2 * kGemmMinPanelCols, rows_possible = M >= 2 * kGemmMinPanelRows;
    if (!cols_possible && !rows_possible) return p;
    p.by_columns = cols_possible && (M <= N || !rows_possible);
    const int64_t extent = p.by_columns ? N : M, grain = p.by_columns ? kGemmColGrain : kGemmRowGrain;
    const int64_t min_step = p.by_columns ? kGemmMinPanelCols : kGemmMinPanelRows;
    const int64_t want = work >= kGemmLargeWork ? kGemmLargePanels : 2;
    const int64_t per = (extent + want - 1) / want;
    p.step = std::max(min_step, (per + grain - 1) / grain * grain);
    p.panels = (extent + p.step - 1) / p.step;
    if (p.panels <= 1) {
        p.panels = 1;
        p.by_columns = true;
        p.step = N;
    }
    return p;
}

// Runs panels [first, last) of `plan`, one serial product each.
template <class T>
void gemm_panels(const GemmPlan& plan, int64_t first, int64_t last, GemmKernel kernel, bool trans_a, bool trans_b,
                 int64_t M, int64_t N, int64_t K, T alpha, const T* A, int64_t lda, const T* B, int64_t ldb, T beta,
                 T* C, int64_t ldc) {
    for (int64_t q = first; q < last; ++q) {
        const int64_t b0 = q * plan.step;
        if (plan.by_columns) {
            // Columns [b0, b0 + n) of C need columns b0.. of op(B): B + b0 (plain) or rows b0.. (trans_b).
            const int64_t n = std::min(N, b0 + plan.step) - b0;
            gemm_serial(kernel, trans_a, trans_b, M, n, K, alpha, A, lda, trans_b ? B + b0 * ldb : B + b0, ldb, beta,
                        C + b0, ldc);
        } else {
            // Rows [b0, b0 + m) of C need rows b0.. of op(A): A + b0 * lda (plain) or columns b0.. (trans_a).
            const int64_t m = std::min(M, b0 + plan.step) - b0;
            gemm_serial(kernel, trans_a, trans_b, m, N, K, alpha, trans_a ? A + b0 : A + b0 * lda, lda, B, ldb, beta,
                        C + b0 * ldc, ldc);
        }
    }
}

// Whether a product runs on the panel microkernels (see the top of this file): float, the avx512 kernel
// path, at least 2 rows and one whole panel (16) of columns.
template <class T>
bool use_microkernels(int64_t M, int64_t N) {
    if constexpr (!std::is_same_v<T, float>) {
        (void)M, (void)N;
        return false;
    } else {
        return M >= 2 && N >= kernels::kPanel && kernels::kernel_path() == kernels::KernelPath::avx512;
    }
}

// The calling thread's buffer for a packed op(B); grows to the largest product seen, then allocates no more.
inline std::vector<float>& microkernel_panel_buffer() {
    thread_local std::vector<float> buffer;
    return buffer;
}

// Floats of the microkernel path's scratch: the packed op(B), op(A) in row blocks when transposed, and the
// slack that aligns the panels to 64 bytes.
inline int64_t microkernel_workspace_floats(bool trans_a, int64_t M, int64_t N, int64_t K) {
    return kernels::packed_floats(K, N) + (trans_a ? M * K : 0) + kernels::kPanel;
}

// C = alpha op(A) op(B) + beta C (+ bias [N] in every row) on the AVX-512 panel microkernels. alpha is folded
// into the packed op(B); beta is 0 (C overwritten), 1 (accumulate) or anything else (C scaled first, then
// accumulated into). A bias is only taken with beta == 0 (the tiles then start from it).
// workspace: null (the calling thread's buffer) or microkernel_workspace_floats(trans_a, M, N, K) floats.
inline void gemm_microkernels(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha,
                              const float* A, int64_t lda, const float* B, int64_t ldb, float beta, float* C,
                              int64_t ldc, const float* bias = nullptr, float* workspace = nullptr) {
    namespace k = kernels;
    const bool accumulate = beta != 0.0f;
    if (accumulate && beta != 1.0f) gemm_scale_c(M, N, beta, C, ldc);
    // One buffer: the packed op(B), then (a transposed op(A) only) op(A) packed in row blocks.
    const int64_t b_floats = k::packed_floats(K, N);
    if (workspace == nullptr) {
        std::vector<float>& buffer = microkernel_panel_buffer();
        const size_t need = size_t(microkernel_workspace_floats(trans_a, M, N, K));
        if (buffer.size() < need) buffer.resize(need);
        workspace = buffer.data();
    }
    const uintptr_t addr = reinterpret_cast<uintptr_t>(workspace);
    float* panels = workspace + ((64 - addr % 64) % 64) / sizeof(float);
    float* lhs = trans_a ? panels + b_floats : nullptr;
    const k::detail::LhsLayout layout = trans_a ? k::detail::LhsLayout::row_blocks : k::detail::LhsLayout::rows;
    const float* a = trans_a ? lhs : A;
    const int64_t P = k::panel_count(N), G = k::group_count(N), RB = k::detail::row_blocks(M);
    // Panel p of op(B) is columns [16 p, 16 p + 16): rows of B when trans_b, columns of B otherwise.
    auto pack_one = [&](int64_t p) {
        const int64_t j0 = p * k::kPanel, nj = std::min(k::kPanel, N - j0);
        k::pack_panels(trans_b, K, nj, trans_b ? B + j0 * ldb : B + j0, ldb, alpha, panels + p * K * k::kPanel);
    };
    const int threads = double(M) * double(N) * double(K) >= kGemmParallelMinWork && !in_parallel_region()
                            ? num_threads()
                            : 1;
    if (threads <= 1) {
        for (int64_t p = 0; p < P; ++p) pack_one(p);
        if (trans_a) k::detail::pack_row_blocks(M, K, A, lda, 0, RB, lhs);
        k::detail::panel_product(k::KernelPath::avx512, layout, 0, G, 0, RB, M, N, K, a, lda, panels, bias,
                                 accumulate, C, ldc);
        return;
    }
    // Chunks: column groups, each cut into R row-block ranges when there are fewer than 2 groups per thread.
    const int64_t R = G >= 2 * threads ? 1 : std::min<int64_t>(RB, (2 * threads + G - 1) / G);
    const int64_t chunks = G * R;
#ifdef _OPENMP
#pragma omp parallel num_threads(threads)
#endif
    {
#ifdef _OPENMP
#pragma omp for schedule(static)
#endif
        for (int64_t p = 0; p < P; ++p) pack_one(p);
        if (trans_a) {
#ifdef _OPENMP
#pragma omp for schedule(static)
#endif
            for (int64_t rb = 0; rb < RB; ++rb) k::detail::pack_row_blocks(M, K, A, lda, rb, rb + 1, lhs);
        }
#ifdef _OPENMP
#pragma omp for schedule(static)
#endif
        for (int64_t c = 0; c < chunks; ++c) {
            const int64_t g = c / R, part = c % R;
            k::detail::panel_product(k::KernelPath::avx512, layout, g, g + 1, RB * part / R, RB * (part + 1) / R, M,
                                     N, K, a, lda, panels, bias, accumulate, C, ldc);
        }
    }
}

}  // namespace detail

// Floats of scratch gemm(..., workspace) may use for a float product of these sizes, whichever kernel path
// runs it (only the microkernel path uses it; the others need no buffer of their own).
inline int64_t gemm_workspace_floats(bool trans_a, int64_t M, int64_t N, int64_t K) {
    return detail::microkernel_workspace_floats(trans_a, M, N, K);
}

// workspace (float only): null, or gemm_workspace_floats(trans_a, M, N, K) floats the product may use as its
// scratch instead of the calling thread's buffer, which grows on first use: a caller that must not allocate
// on a thread it does not own (the tracker's attention on pool threads) passes its own.
template <class T>
void gemm(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, T alpha, const T* A, int64_t lda, const T* B,
          int64_t ldb, T beta, T* C, int64_t ldc, float* workspace = nullptr) {
    detail::gemm_check(trans_a, trans_b, M, N, K, A, lda, B, ldb, C, ldc);
    if (M == 0 || N == 0) return;
    if (K == 0 || alpha == T(0)) {
        detail::gemm_scale_c(M, N, beta, C, ldc);
        return;
    }
    if constexpr (std::is_same_v<T, float>) {
        if (detail::use_microkernels<T>(M, N)) {
            detail::gemm_microkernels(trans_a, trans_b, M, N, K, alpha, A, lda, B, ldb, beta, C, ldc, nullptr,
                                      workspace);
            return;
        }
    }
    (void)workspace;
    const detail::GemmPlan plan = detail::gemm_plan(M, N, K);
    const detail::GemmKernel kernel = detail::gemm_kernel(M, N, K);
    const int threads =
        plan.panels > 1 && !in_parallel_region() ? int(std::min<int64_t>(num_threads(), plan.panels)) : 1;
    if (threads <= 1) {
        detail::gemm_panels(plan, 0, plan.panels, kernel, trans_a, trans_b, M, N, K, alpha, A, lda, B, ldb, beta, C,
                            ldc);
        return;
    }
#ifdef _OPENMP
#pragma omp parallel num_threads(threads)
    {
        // A contiguous range of panels per thread (the team may be smaller than asked for).
        const int64_t t = omp_get_thread_num(), nt = omp_get_num_threads();
        detail::gemm_panels(plan, plan.panels * t / nt, plan.panels * (t + 1) / nt, kernel, trans_a, trans_b, M, N, K,
                            alpha, A, lda, B, ldb, beta, C, ldc);
    }
#endif
}

// C [M, N] = A [M, K] B^T + bias: a linear layer's forward (B stored [N, K], PyTorch's weight layout; bias [N]
// added to every row, or null). C's old contents are ignored (it may be uninitialized memory). On the
// microkernel path the tiles start from the bias; elsewhere the rows are filled with it and gemm adds.
template <class T>
void gemm_nt_bias(int64_t M, int64_t N, int64_t K, const T* A, int64_t lda, const T* B, int64_t ldb, const T* bias,
                  T* C, int64_t ldc) {
    detail::gemm_check(false, true, M, N, K, A, lda, B, ldb, C, ldc);
    if constexpr (std::is_same_v<T, float>) {
        if (K > 0 && detail::use_microkernels<T>(M, N)) {
            detail::gemm_microkernels(false, true, M, N, K, 1.0f, A, lda, B, ldb, 0.0f, C, ldc, bias);
            return;
        }
    }
    for (int64_t i = 0; i < M; ++i) {
        if (bias)
            std::copy(bias, bias + N, C + i * ldc);
        else
            std::fill(C + i * ldc, C + i * ldc + N, T(0));
    }
    gemm<T>(false, true, M, N, K, T(1), A, lda, B, ldb, T(1), C, ldc);
}

}  // namespace sparsepose
