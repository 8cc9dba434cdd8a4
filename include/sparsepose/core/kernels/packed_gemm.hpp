#pragma once
// GEMM with a pre-packed weight operand: the product of every nn.Linear-style layer, y = x W^T + b.
//
// Shapes:  A: [M, K] row-major (lda >= K)     W: [N, K] row-major (PyTorch's weight layout), packed once
//          bias: [N] or null                  C: [M, N] row-major (ldc >= N)
//   gemm_packed:             C = A W^T (+ bias) (+ C when accumulate)
//   gemm_packed_activation:  C = act(A W^T + bias)   (the bias + activation of each 64-column block done by
//                            the thread that computed it, in the same chunk; _beside: with a side task)
//   gemm_packed_per_head:    C = A W^T + bias, W the q | k | v of attention heads: one chunk per head, with
//                            the head's own work (its attention) after it, on the same thread
//
// Packed layout (PackedWeights): W cut into PANELS of kPanel = 16 output columns; panel p holds W's rows
// 16p .. 16p+15, stored k-major, so one k step of a panel is 16 consecutive floats (one 64-byte line):
//     panels[(p * K + k) * 16 + j] = W[16 p + j, k]     (zeros past row N - 1)
// The layout is the same for every path: the AVX-512 microkernel reads 1-4 panels per k step (one zmm
// each), the AVX2 one reads 1 panel (two ymm). Packing is done ONCE, when a model is loaded (or once per
// optimizer step in training), never per call.
// bf16 weights (Precision::bf16, bf16.hpp; inference only): the same panels of 16 columns, but one step is
// a PAIR of depths (kp = k / 2), the unit of vdpbf16ps, 32 bf16 values (one 64-byte line):
//     panels16[((p * Kp + kp) * 16 + j) * 2 + t] = bf16(W[16 p + j, 2 kp + t])   (Kp = ceil(K / 2); zeros past
//                                                                                 row N - 1 and depth K - 1)
// A is rounded to bf16 pairs once per product (into a buffer of the calling thread, grown on first use);
// the products accumulate in float32 (C, bias and accumulate stay float32).
//
// Microkernels and tiling: panel_kernels.hpp (shared with sparsepose::gemm, which packs op(B) per call):
//   AVX-512 6 rows x 4 panels, AVX2 6 rows x 1 panel, AVX512_BF16 6 rows x 4 panels (bf16 weights need this
//   path: require_bf16 in cpu.hpp); the 61-row products of the paper-size model are 11 balanced row blocks
//   (6 x 6 + 5 x 5). portable: Eigen's blocked GEMM (core/gemm.hpp) on the unpacked W (PackedWeights keeps
//   a pointer to it).
//
// Threads: each column group (64 columns) is one chunk of core/thread_pool.hpp's parallel_chunks, run by
// whichever thread claims it; every C element is computed by the same microkernel over the same depth
// blocks in the same order whoever runs it, so results are bit-identical for any thread count
// (tests/test_core_kernels.cpp checks this). While a thread computes a group it prefetches the weights of
// the group it will likely compute next (likely_next_chunk; panel_kernels.hpp, "Prefetch").
// Products below kPackedParallelMinWork multiply-adds run on the calling thread.
#include <algorithm>
#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

#include "../error.hpp"
#include "../gemm.hpp"
#include "../parallel.hpp"
#include "../thread_pool.hpp"
#include "activation.hpp"
#include "bf16.hpp"
#include "cpu.hpp"
#include "gemv.hpp"
#include "panel_kernels.hpp"

namespace sparsepose::kernels {

inline constexpr double kPackedParallelMinWork = double(1 << 19);

// The weight W [N, K] packed into panels (see the top of this file), plus the unpacked W for the portable
// path. `source` must outlive the PackedWeights (it points into the model's parameter).
struct PackedWeights {
    int64_t N = 0, K = 0, ld = 0;  // ld: row stride of source
    const float* source = nullptr;
    std::vector<float> storage;    // panels() is storage aligned to 64 bytes
    int64_t offset = 0;

    Precision precision = Precision::fp32;
    std::vector<uint16_t> storage16;  // bf16 panels (Precision::bf16): panels_bf16() is storage16 aligned to 64 bytes
    int64_t offset16 = 0;

    int64_t panel_count() const { return (N + kPanel - 1) / kPanel; }
    int64_t pair_count() const { return (K + 1) / 2; }
    const float* panels() const { return storage.data() + offset; }
    const uint16_t* panels_bf16() const { return storage16.data() + offset16; }
    bool empty() const { return source == nullptr; }
};

// Plain reference: C = A W^T (+ bias) (+ C when accumulate), W unpacked [N, K] with row stride ldw.
inline void gemm_packed_ref(int64_t M, int64_t N, int64_t K, const float* A, int64_t lda, const float* W, int64_t ldw,
                            const float* bias, bool accumulate, float* C, int64_t ldc) {
    for (int64_t i = 0; i < M; ++i)
        for (int64_t j = 0; j < N; ++j) {
            double acc = 0;
            for (int64_t k = 0; k < K; ++k) acc += double(A[i * lda + k]) * double(W[j * ldw + k]);
            if (bias) acc += bias[j];
            if (accumulate) acc += C[i * ldc + j];
            C[i * ldc + j] = float(acc);
        }
}

// Plain reference of a product with bf16 weights: C = bf16(A) bf16(W)^T (+ bias) (+ C when accumulate), every
// factor rounded to the nearest bf16 (round_to_bf16), the sums in double. gemm_packed on bf16 weights equals
// it up to float32 accumulation order.
inline void gemm_packed_bf16_ref(int64_t M, int64_t N, int64_t K, const float* A, int64_t lda, const float* W,
                                 int64_t ldw, const float* bias, bool accumulate, float* C, int64_t ldc) {
    for (int64_t i = 0; i < M; ++i)
        for (int64_t j = 0; j < N; ++j) {
            double acc = 0;
            for (int64_t k = 0; k < K; ++k)
                acc += double(round_to_bf16(A[i * lda + k])) * double(round_to_bf16(W[j * ldw + k]));
            if (bias) acc += bias[j];
            if (accumulate) acc += C[i * ldc + j];
            C[i * ldc + j] = float(acc);
        }
}

// Packs W [N, K] (row stride ldw) into `out` in `precision`, reusing its storage when the size is unchanged
// (so repacking after an optimizer step allocates nothing). `what` names the tensor in errors.
inline void pack_weights(const float* W, int64_t N, int64_t K, int64_t ldw, PackedWeights& out,
                         const std::string& what = "weight", Precision precision = Precision::fp32) {
    if (N < 1 || K < 1 || ldw < K || W == nullptr)
        fail("pack_weights: ", what, " must be a non-empty [N, K] matrix with row stride >= K, got N=", N, " K=", K,
             " stride=", ldw);
    out.N = N;
    out.K = K;
    out.ld = ldw;
    out.source = W;
    out.precision = precision;
    const int64_t P = (N + kPanel - 1) / kPanel;
    if (precision == Precision::bf16) {
        std::vector<float>().swap(out.storage);  // the fp32 panels are not used
        const int64_t Kp = (K + 1) / 2;
        const size_t need16 = size_t(P * Kp * 2 * kPanel + 2 * kPanel);
        if (out.storage16.size() != need16) out.storage16.assign(need16, 0);
        const uintptr_t a16 = reinterpret_cast<uintptr_t>(out.storage16.data());
        out.offset16 = int64_t(((64 - a16 % 64) % 64) / sizeof(uint16_t));
        uint16_t* dst16 = out.storage16.data() + out.offset16;
        for (int64_t p = 0; p < P; ++p)
            for (int64_t kp = 0; kp < Kp; ++kp)
                for (int64_t j = 0; j < kPanel; ++j)
                    for (int64_t t = 0; t < 2; ++t) {
                        const int64_t row = p * kPanel + j, k = 2 * kp + t;
                        dst16[((p * Kp + kp) * kPanel + j) * 2 + t] =
                            row < N && k < K ? float_to_bf16(W[row * ldw + k]) : uint16_t(0);
                    }
        return;
    }
    std::vector<uint16_t>().swap(out.storage16);
    const size_t need = size_t(P * K * kPanel + kPanel);
    if (out.storage.size() != need) out.storage.assign(need, 0.0f);
    const uintptr_t addr = reinterpret_cast<uintptr_t>(out.storage.data());
    out.offset = int64_t(((64 - addr % 64) % 64) / sizeof(float));
    pack_panels(true, K, N, W, ldw, 1.0f, out.storage.data() + out.offset);  // op(B) = W^T
}

inline PackedWeights pack_weights(const float* W, int64_t N, int64_t K, int64_t ldw, const std::string& what = "weight",
                                  Precision precision = Precision::fp32) {
    PackedWeights p;
    pack_weights(W, N, K, ldw, p, what, precision);
    return p;
}

namespace detail {

// The weight prefetch of a thread computing column groups [g0, g1) (panel_kernels.hpp, GroupPrefetch):
// within the range, then `after`, the group this thread is expected to compute next (-1: unknown).
inline GroupPrefetch prefetch_then(int64_t after) { return GroupPrefetch{true, after}; }

// Columns groups [g0, g1) of the product, every row block, every depth block (fp32 weights), prefetching
// as pf says.
inline void packed_groups(KernelPath path, int64_t g0, int64_t g1, int64_t M, const float* A, int64_t lda,
                          const PackedWeights& W, const float* bias, bool accumulate, float* C, int64_t ldc,
                          GroupPrefetch pf = prefetch_then(-1)) {
    panel_product(path, LhsLayout::rows, g0, g1, 0, row_blocks(M), M, W.N, W.K, A, lda, W.panels(), bias, accumulate, C,
                  ldc, pf);
}

// packed_groups for bf16 weights: A2 = A as bf16 pairs [M, Kp] (rows_to_bf16_pairs); depth blocks of
// kDepthBlock / 2 pairs.
inline void packed_groups_bf16(int64_t g0, int64_t g1, int64_t M, const uint32_t* A2, const PackedWeights& W,
                               const float* bias, bool accumulate, float* C, int64_t ldc,
                               GroupPrefetch pf = prefetch_then(-1)) {
#if SPARSEPOSE_X86_KERNELS
    const int64_t Kp = W.pair_count(), pair_block = kDepthBlock / 2;
    const uint16_t* panels = W.panels_bf16();
    const int64_t panel_bytes = Kp * 2 * kPanel * int64_t(sizeof(uint16_t));
    for_each_microtile(g0, g1, 0, row_blocks(M), M, W.N, bias, accumulate, C, ldc, panels, panel_bytes, pf,
                       [&](int64_t i0, int64_t mr, int64_t p0, int64_t np, const float* gb, float* c, int64_t cl,
                           PrefetchLines share) {
                           for (int64_t q0 = 0; q0 < Kp; q0 += pair_block) {
                               const int64_t qc = std::min(pair_block, Kp - q0);
                               const TileInit init = depth_block_init(q0 == 0, accumulate, gb);
                               bf16_kernel(mr, np)(qc, A2 + i0 * Kp + q0, Kp, panels + (p0 * Kp + q0) * 2 * kPanel,
                                                   Kp * 2 * kPanel, init, gb, c, cl, share);
                               share.start += 64 * std::min(qc, share.lines);  // the rest in later depth blocks
                               share.lines -= std::min(qc, share.lines);
                           }
                       });
#else
    (void)g0, (void)g1, (void)M, (void)A2, (void)W, (void)bias, (void)accumulate, (void)C, (void)ldc, (void)pf;
#endif
}

// The calling thread's buffer for A as bf16 pairs; grows to the largest product seen, then allocates no more.
inline std::vector<uint32_t>& bf16_pair_buffer() {
    thread_local std::vector<uint32_t> buffer;
    return buffer;
}

// A [M, K] rounded to bf16 pairs [M, Kp] (Kp = W.pair_count()) in the calling thread's buffer.
inline const uint32_t* bf16_pairs_of(int64_t M, const float* A, int64_t lda, const PackedWeights& W) {
    std::vector<uint32_t>& buffer = bf16_pair_buffer();
    const size_t need = size_t(M * W.pair_count());
    if (buffer.size() < need) buffer.resize(need);
#if SPARSEPOSE_X86_KERNELS
    rows_to_bf16_pairs(M, W.K, A, lda, buffer.data());
#else
    (void)A, (void)lda;
#endif
    return buffer.data();
}

}  // namespace detail

namespace detail {

// gemm_packed, then epilogue(j0, j1) on columns [j0, j1) of all M rows of C, called once per column range
// by the thread that computed it, right after (the block is still in that core's cache, and the epilogue
// needs no fork / join of its own). gemm_packed passes a no-op; gemm_packed_activation a bias + activation.
// side(): work independent of the product, run once by the calling thread right after the product's job
// is published (parallel_chunks_beside), so with 2 threads the other thread computes column groups
// meanwhile; without threads it runs first. It must not run bf16 products (the caller's bf16 pair buffer
// holds this product's A).
using NoSide = sparsepose::detail::NoCallerTask;
template <class Epilogue, class Side = NoSide>
void gemm_packed_then(int64_t M, const float* A, int64_t lda, const PackedWeights& W, const float* bias,
                      bool accumulate, float* C, int64_t ldc, KernelPath path, Epilogue&& epilogue,
                      Side&& side = Side()) {
    if (W.empty()) fail("gemm_packed: the weight was never packed (pack_weights)");
    if (M < 0 || lda < W.K || ldc < W.N || (M > 0 && (A == nullptr || C == nullptr)))
        fail("gemm_packed: A [", M, ", ", W.K, "] (lda ", lda, ") times packed W^T [", W.K, ", ", W.N, "] into C (ldc ",
             ldc, "): bad size, stride or null pointer");
    if (M == 0) {
        side();
        return;
    }
    const int64_t group_columns = kGroupPanels * kPanel;
    auto group_epilogue = [&](int64_t g) { epilogue(g * group_columns, std::min(W.N, (g + 1) * group_columns)); };
    if (W.precision == Precision::bf16) {
        if (!cpu_supports_bf16() || path != KernelPath::avx512) require_bf16(path, "gemm_packed");
        if (bias && accumulate) {
            for (int64_t i = 0; i < M; ++i)
                for (int64_t j = 0; j < W.N; ++j) C[i * ldc + j] += bias[j];
            bias = nullptr;
        }
        const uint32_t* a2 = detail::bf16_pairs_of(M, A, lda, W);
        const int64_t groups = (W.panel_count() + kGroupPanels - 1) / kGroupPanels;
        const double work = double(M) * double(W.N) * double(W.K);
        const int threads = work >= 2 * kPackedParallelMinWork && groups > 1 && !in_parallel_region()
                                ? int(std::min<int64_t>(num_threads(), groups))
                                : 1;
        if (threads <= 1) {
            side();
            detail::packed_groups_bf16(0, groups, M, a2, W, bias, accumulate, C, ldc);
            epilogue(0, W.N);
            return;
        }
        parallel_chunks_beside(groups, threads, side, [&](int64_t g) {
            detail::packed_groups_bf16(g, g + 1, M, a2, W, bias, accumulate, C, ldc,
                                       detail::prefetch_then(likely_next_chunk(g)));
            group_epilogue(g);
        });
        return;
    }
    if (path == KernelPath::portable || !cpu_supports(path)) {
        if (path != KernelPath::portable) require_kernel_path(path, "gemm_packed");
        side();
        if (M == 1) {  // Eigen's GEMV on maps: allocation-free (gemm's one-row path is not)
            gemv(W.N, W.K, W.source, W.ld, A, bias, accumulate, C);
            epilogue(0, W.N);
            return;
        }
        if (bias && !accumulate)
            for (int64_t i = 0; i < M; ++i) std::copy(bias, bias + W.N, C + i * ldc);
        else if (bias)
            for (int64_t i = 0; i < M; ++i)
                for (int64_t j = 0; j < W.N; ++j) C[i * ldc + j] += bias[j];
        gemm<float>(false, true, M, W.N, W.K, 1.0f, A, lda, W.source, W.ld, bias || accumulate ? 1.0f : 0.0f, C, ldc);
        epilogue(0, W.N);
        return;
    }
    if (bias && accumulate) {  // C += bias first; the microkernels then start from C
        for (int64_t i = 0; i < M; ++i)
            for (int64_t j = 0; j < W.N; ++j) C[i * ldc + j] += bias[j];
        bias = nullptr;
    }
    const int64_t groups = (W.panel_count() + kGroupPanels - 1) / kGroupPanels;
    const double work = double(M) * double(W.N) * double(W.K);
    const int threads = work >= kPackedParallelMinWork && groups > 1 && !in_parallel_region()
                            ? int(std::min<int64_t>(num_threads(), groups))
                            : 1;
    if (threads <= 1) {
        side();
        detail::packed_groups(path, 0, groups, M, A, lda, W, bias, accumulate, C, ldc);
        epilogue(0, W.N);
        return;
    }
    // One chunk per 64-column group, claimed by whichever thread is free (core/thread_pool.hpp); the side
    // task on the calling thread first.
    parallel_chunks_beside(groups, threads, side, [&](int64_t g) {
        detail::packed_groups(path, g, g + 1, M, A, lda, W, bias, accumulate, C, ldc,
                              detail::prefetch_then(likely_next_chunk(g)));
        group_epilogue(g);
    });
}

}  // namespace detail

// C [M, N] = A [M, K] W^T (+ bias [N]) (+ C when accumulate). W packed by pack_weights. C must not alias A.
// path: the kernel path (default: kernel_path()). Throws on a shape mismatch, naming the sizes.
inline void gemm_packed(int64_t M, const float* A, int64_t lda, const PackedWeights& W, const float* bias,
                        bool accumulate, float* C, int64_t ldc, KernelPath path = kernel_path()) {
    detail::gemm_packed_then(M, A, lda, W, bias, accumulate, C, ldc, path, [](int64_t, int64_t) {});
}

// C = act(A W^T + bias): the feed-forward's first layer. The same values as gemm_packed without the bias,
// then bias_activation (activation.hpp) on each row, bit for bit: the bias is added by bias_activation, after
// the product, as that two-pass form does. Each 64-column block gets its bias + activation from the thread
// that computed it.
inline void gemm_packed_activation(int64_t M, const float* A, int64_t lda, const PackedWeights& W, const float* bias,
                                   Activation act, float* C, int64_t ldc, KernelPath path = kernel_path()) {
    detail::gemm_packed_then(M, A, lda, W, nullptr, false, C, ldc, path, [&](int64_t j0, int64_t j1) {
        for (int64_t i = 0; i < M; ++i) bias_activation(j1 - j0, C + i * ldc + j0, bias ? bias + j0 : nullptr, act);
    });
}

// gemm_packed_activation with a side task: side() (work that neither reads nor writes A or C) runs once, on
// the calling thread, right after the product's job is published. With 2 threads the other thread computes
// column groups meanwhile, and the caller then joins it: serial work overlapped with a product at no fork /
// join of its own (the tracker runs its LSTM's history steps beside the encoder's feed-forward this way,
// runtime/pipeline.hpp). A worker never holds the side task, so a descheduled worker cannot delay it.
// Without threads (or below the parallel size) side() runs first. C is the same, bit for bit, as
// gemm_packed_activation's. side must not throw nor run bf16 products; its products run on its thread alone.
template <class Side>
void gemm_packed_activation_beside(int64_t M, const float* A, int64_t lda, const PackedWeights& W, const float* bias,
                                   Activation act, float* C, int64_t ldc, Side&& side,
                                   KernelPath path = kernel_path()) {
    detail::gemm_packed_then(
        M, A, lda, W, nullptr, false, C, ldc, path,
        [&](int64_t j0, int64_t j1) {
            for (int64_t i = 0; i < M; ++i) bias_activation(j1 - j0, C + i * ldc + j0, bias ? bias + j0 : nullptr, act);
        },
        side);
}

// The q | k | v projection of multi-head attention, one head per chunk, with the head's own work after it:
//   W [parts D, K]: `parts` blocks of D rows (q, k, v), each `heads` runs of dh = D / heads rows
//   C [M, parts D] = A W^T + bias; chunk h computes C's columns p D + h dh .. p D + (h + 1) dh - 1 of every
//   part p (head h's q, k and v), then calls per_head(h) on the same thread, while they are in its cache.
// So a head's attention runs where its q, k and v were computed, with no fork / join of its own (at 2
// threads the column split of a plain product left each head's k and v half on the other core). Needs dh a
// multiple of 64 (the microkernels' column groups): a clear error otherwise. C's values are the same, bit
// for bit, as gemm_packed's. The portable path runs gemm_packed, then per_head for every head.
template <class PerHead>
void gemm_packed_per_head(int64_t M, const float* A, int64_t lda, const PackedWeights& W, const float* bias, float* C,
                          int64_t ldc, int64_t parts, int64_t heads, PerHead&& per_head,
                          KernelPath path = kernel_path()) {
    if (W.empty()) fail("gemm_packed_per_head: the weight was never packed (pack_weights)");
    const int64_t group_columns = kGroupPanels * kPanel;
    const int64_t D = parts > 0 ? W.N / parts : 0, dh = heads > 0 ? D / heads : 0;
    if (parts < 1 || heads < 1 || dh < 1 || parts * heads * dh != W.N || dh % group_columns != 0)
        fail("gemm_packed_per_head: ", W.N, " weight rows are not ", parts, " parts of ", heads,
             " heads of a multiple of ", group_columns, " rows");
    if (M < 0 || lda < W.K || ldc < W.N || (M > 0 && (A == nullptr || C == nullptr)))
        fail("gemm_packed_per_head: A [", M, ", ", W.K, "] (lda ", lda, ") times packed W^T [", W.K, ", ", W.N,
             "] into C (ldc ", ldc, "): bad size, stride or null pointer");
    if (M == 0) return;
    const bool bf16 = W.precision == Precision::bf16;
    if (!bf16 && (path == KernelPath::portable || !cpu_supports(path))) {
        gemm_packed(M, A, lda, W, bias, false, C, ldc, path);
        for (int64_t h = 0; h < heads; ++h) per_head(h);
        return;
    }
    const uint32_t* a2 = nullptr;
    if (bf16) {
        if (!cpu_supports_bf16() || path != KernelPath::avx512) require_bf16(path, "gemm_packed_per_head");
        a2 = detail::bf16_pairs_of(M, A, lda, W);
    }
    const int64_t head_groups = dh / group_columns, part_groups = D / group_columns;
    auto head_chunk = [&](int64_t h) {
        // After part p's groups: part p + 1's of the same head, then the first of the head this thread
        // likely runs next (the weight prefetch, panel_kernels.hpp).
        const int64_t next_head = likely_next_chunk(h);
        for (int64_t p = 0; p < parts; ++p) {
            const int64_t g0 = p * part_groups + h * head_groups;
            const int64_t after = p + 1 < parts                     ? g0 + part_groups
                                  : next_head >= 0 && next_head < heads ? next_head * head_groups
                                                                        : -1;
            if (bf16)
                detail::packed_groups_bf16(g0, g0 + head_groups, M, a2, W, bias, false, C, ldc,
                                           detail::prefetch_then(after));
            else
                detail::packed_groups(path, g0, g0 + head_groups, M, A, lda, W, bias, false, C, ldc,
                                      detail::prefetch_then(after));
        }
        per_head(h);
    };
    const double work = double(M) * double(W.N) * double(W.K);
    const int threads = work >= (bf16 ? 2 : 1) * kPackedParallelMinWork && heads > 1 && !in_parallel_region()
                            ? int(std::min<int64_t>(num_threads(), heads))
                            : 1;
    if (threads <= 1) {
        for (int64_t h = 0; h < heads; ++h) head_chunk(h);
        return;
    }
    parallel_chunks(heads, threads, head_chunk);
}

}  // namespace sparsepose::kernels
