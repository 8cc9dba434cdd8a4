#pragma once
// GEMM with a pre-packed weight operand: the product of every nn.Linear-style layer, y = x W^T + b.
//
// Shapes:  A: [M, K] row-major (lda >= K)     W: [N, K] row-major (PyTorch's weight layout), packed once
//          bias: [N] or null                  C: [M, N] row-major (ldc >= N)
//   gemm_packed:  C = A W^T (+ bias) (+ C when accumulate)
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
// Microkernels (register blocking; MR rows of A broadcast against NV panels):
//   AVX-512: MR <= 6 rows x NV <= 4 panels (64 columns): 24 zmm accumulators + 4 panel loads + 1 broadcast
//            out of 32 registers. The 61-row products of the paper-size model are cut into 11 row blocks
//            (6 x 6 + 5 x 5 rows: balanced, so no block runs nearly empty).
//   AVX2:    MR <= 6 rows x 1 panel (two ymm): 12 accumulators + 2 loads + 1 broadcast out of 16.
//   portable: Eigen's blocked GEMM (core/gemm.hpp) on the unpacked W (PackedWeights keeps a pointer to it).
//   AVX512_BF16 (bf16 weights): MR <= 6 rows x NV <= 4 panels as above, one vdpbf16ps (two depths) per
//            accumulator and pair step. bf16 weights need this path (require_bf16 in cpu.hpp).
// K is walked in blocks of kDepthBlock (the panel block of a kDepthBlock x 64 tile, 64 KB, stays in L2 and
// mostly L1 while all row blocks pass over it); C accumulates across depth blocks in memory.
//
// Threads: each column group (64 columns) is one chunk of core/thread_pool.hpp's parallel_chunks, run by
// whichever thread claims it; every C element is computed by the same microkernel over the same depth
// blocks in the same order whoever runs it, so results are bit-identical for any thread count
// (tests/test_core_kernels.cpp checks this).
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
#include "bf16.hpp"
#include "cpu.hpp"
#include "gemv.hpp"

namespace sparsepose::kernels {

inline constexpr int64_t kPanel = 16;        // output columns per packed panel
inline constexpr int64_t kGroupPanels = 4;   // panels per AVX-512 microtile (64 columns)
inline constexpr int64_t kMaxRows = 6;       // rows of A per microtile
inline constexpr int64_t kDepthBlock = 256;  // depth (K) per pass over C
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
    float* dst = out.storage.data() + out.offset;
    for (int64_t p = 0; p < P; ++p) {
        float* panel = dst + p * K * kPanel;
        const int64_t j0 = p * kPanel, nj = std::min(kPanel, N - j0);
        for (int64_t j = 0; j < kPanel; ++j) {
            if (j < nj) {
                const float* wr = W + (j0 + j) * ldw;
                for (int64_t k = 0; k < K; ++k) panel[k * kPanel + j] = wr[k];
            } else {
                for (int64_t k = 0; k < K; ++k) panel[k * kPanel + j] = 0.0f;
            }
        }
    }
}

inline PackedWeights pack_weights(const float* W, int64_t N, int64_t K, int64_t ldw, const std::string& what = "weight",
                                  Precision precision = Precision::fp32) {
    PackedWeights p;
    pack_weights(W, N, K, ldw, p, what, precision);
    return p;
}

namespace detail {

// How the first depth block starts the C tile: from C (accumulate), from zero, or from the bias.
enum class TileInit { load, zero, bias };

// How a microtile starts a depth block: its first block writes C (from the bias, or zero) unless the
// product accumulates into C; every later block adds to what the earlier ones stored.
inline TileInit depth_block_init(bool first_block, bool accumulate, const float* bias) {
    if (!first_block || accumulate) return TileInit::load;
    return bias ? TileInit::bias : TileInit::zero;
}

#if SPARSEPOSE_X86_KERNELS
// The MR x NV zmm accumulators of an AVX-512 microtile (fp32 and bf16): started from C, the bias or zero,
// and stored back to C [MR, 16 NV] (row stride ldc).
template <int MR, int NV>
__attribute__((target("avx512f"), always_inline)) inline void start_tile(__m512 (&acc)[MR][NV], TileInit init,
                                                                          const float* bias, const float* C, int64_t ldc) {
    for (int i = 0; i < MR; ++i)
        for (int v = 0; v < NV; ++v) {
            if (init == TileInit::load)
                acc[i][v] = _mm512_loadu_ps(C + i * ldc + 16 * v);
            else if (init == TileInit::bias)
                acc[i][v] = _mm512_loadu_ps(bias + 16 * v);
            else
                acc[i][v] = _mm512_setzero_ps();
        }
}
template <int MR, int NV>
__attribute__((target("avx512f"), always_inline)) inline void store_tile(const __m512 (&acc)[MR][NV], float* C,
                                                                          int64_t ldc) {
    for (int i = 0; i < MR; ++i)
        for (int v = 0; v < NV; ++v) _mm512_storeu_ps(C + i * ldc + 16 * v, acc[i][v]);
}

// AVX-512 microtile: C[0:MR, 0:16 NV] (init) += A[0:MR, 0:kc] * panels (NV panels at stride pstride floats).
template <int MR, int NV>
__attribute__((target("avx512f,avx512bw,avx512vl,fma"))) void micro_avx512(int64_t kc, const float* A, int64_t lda,
                                                                        const float* B, int64_t pstride, TileInit init,
                                                                        const float* bias, float* C, int64_t ldc) {
    __m512 acc[MR][NV];
    start_tile<MR, NV>(acc, init, bias, C, ldc);
    for (int64_t k = 0; k < kc; ++k) {
        __m512 b[NV];
        for (int v = 0; v < NV; ++v) b[v] = _mm512_loadu_ps(B + v * pstride + k * 16);
        for (int i = 0; i < MR; ++i) {
            const __m512 a = _mm512_set1_ps(A[i * lda + k]);
            for (int v = 0; v < NV; ++v) acc[i][v] = _mm512_fmadd_ps(a, b[v], acc[i][v]);
        }
    }
    store_tile<MR, NV>(acc, C, ldc);
}

// AVX2 microtile: C[0:MR, 0:16] (init) += A[0:MR, 0:kc] * one panel.
template <int MR>
__attribute__((target("avx2,fma"))) void micro_avx2(int64_t kc, const float* A, int64_t lda, const float* B,
                                                     TileInit init, const float* bias, float* C, int64_t ldc) {
    __m256 acc[MR][2];
    for (int i = 0; i < MR; ++i)
        for (int v = 0; v < 2; ++v) {
            if (init == TileInit::load)
                acc[i][v] = _mm256_loadu_ps(C + i * ldc + 8 * v);
            else if (init == TileInit::bias)
                acc[i][v] = _mm256_loadu_ps(bias + 8 * v);
            else
                acc[i][v] = _mm256_setzero_ps();
        }
    for (int64_t k = 0; k < kc; ++k) {
        const __m256 b0 = _mm256_loadu_ps(B + k * 16), b1 = _mm256_loadu_ps(B + k * 16 + 8);
        for (int i = 0; i < MR; ++i) {
            const __m256 a = _mm256_broadcast_ss(A + i * lda + k);
            acc[i][0] = _mm256_fmadd_ps(a, b0, acc[i][0]);
            acc[i][1] = _mm256_fmadd_ps(a, b1, acc[i][1]);
        }
    }
    for (int i = 0; i < MR; ++i) {
        _mm256_storeu_ps(C + i * ldc, acc[i][0]);
        _mm256_storeu_ps(C + i * ldc + 8, acc[i][1]);
    }
}

using MicroAvx512 = void (*)(int64_t, const float*, int64_t, const float*, int64_t, TileInit, const float*, float*,
                             int64_t);
using MicroAvx2 = void (*)(int64_t, const float*, int64_t, const float*, TileInit, const float*, float*, int64_t);

// The microkernel tables: Pick<F>(mr, nv) returns F<MR, NV>::fn for 1 <= mr <= 6 rows, 1 <= nv <= 4 panels.
template <template <int, int> class F, int MR>
typename F<1, 1>::Fn pick_panels(int64_t nv) {
    switch (nv) {
        case 1: return F<MR, 1>::fn;
        case 2: return F<MR, 2>::fn;
        case 3: return F<MR, 3>::fn;
        default: return F<MR, 4>::fn;
    }
}
template <template <int, int> class F>
typename F<1, 1>::Fn pick_microkernel(int64_t mr, int64_t nv) {
    switch (mr) {
        case 1: return pick_panels<F, 1>(nv);
        case 2: return pick_panels<F, 2>(nv);
        case 3: return pick_panels<F, 3>(nv);
        case 4: return pick_panels<F, 4>(nv);
        case 5: return pick_panels<F, 5>(nv);
        default: return pick_panels<F, 6>(nv);
    }
}
template <int MR, int NV>
struct Avx512Micro {
    using Fn = MicroAvx512;
    static constexpr Fn fn = &micro_avx512<MR, NV>;
};
template <int MR, int NV>
struct Avx2Micro {  // one panel per call: NV is ignored
    using Fn = MicroAvx2;
    static constexpr Fn fn = &micro_avx2<MR>;
};
inline MicroAvx512 avx512_kernel(int64_t mr, int64_t nv) { return pick_microkernel<Avx512Micro>(mr, nv); }
inline MicroAvx2 avx2_kernel(int64_t mr) { return pick_microkernel<Avx2Micro>(mr, 1); }

// AVX512_BF16 microtile: C[0:MR, 0:16 NV] (init) += A2[0:MR, 0:kpc] * bf16 panels, A2 holding bf16 PAIRS
// (row stride lda pairs), each panel pstride bf16 values apart. One vdpbf16ps adds two depths per lane.
template <int MR, int NV>
__attribute__((target("avx512f,avx512bw,avx512vl,avx512bf16,fma"))) void micro_bf16(
    int64_t kpc, const uint32_t* A2, int64_t lda, const uint16_t* B, int64_t pstride, TileInit init, const float* bias,
    float* C, int64_t ldc) {
    __m512 acc[MR][NV];
    start_tile<MR, NV>(acc, init, bias, C, ldc);
    for (int64_t kp = 0; kp < kpc; ++kp) {
        __m512i b[NV];
        for (int v = 0; v < NV; ++v) b[v] = _mm512_loadu_si512(B + v * pstride + kp * 32);
        for (int i = 0; i < MR; ++i) {
            const __m512i a = _mm512_set1_epi32(static_cast<int>(A2[i * lda + kp]));
            for (int v = 0; v < NV; ++v) acc[i][v] = _mm512_dpbf16_ps(acc[i][v], (__m512bh)a, (__m512bh)b[v]);
        }
    }
    store_tile<MR, NV>(acc, C, ldc);
}

using MicroBf16 = void (*)(int64_t, const uint32_t*, int64_t, const uint16_t*, int64_t, TileInit, const float*, float*,
                           int64_t);
template <int MR, int NV>
struct Bf16Micro {
    using Fn = MicroBf16;
    static constexpr Fn fn = &micro_bf16<MR, NV>;
};
inline MicroBf16 bf16_kernel(int64_t mr, int64_t nv) { return pick_microkernel<Bf16Micro>(mr, nv); }

// A [M, K] -> bf16 pairs A2 [M, Kp] (Kp = ceil(K / 2); an odd K's last pair has a zero second half), rounded
// to nearest even as float_to_bf16.
__attribute__((target("avx512f,avx512bw,avx512vl,avx512bf16"))) inline void rows_to_bf16_pairs(
    int64_t M, int64_t K, const float* A, int64_t lda, uint32_t* A2) {
    const int64_t Kp = (K + 1) / 2;
    for (int64_t i = 0; i < M; ++i) {
        const float* a = A + i * lda;
        uint16_t* d = reinterpret_cast<uint16_t*>(A2 + i * Kp);
        int64_t k = 0;
        for (; k + 32 <= K; k += 32) {
            const __m512bh h = _mm512_cvtne2ps_pbh(_mm512_loadu_ps(a + k + 16), _mm512_loadu_ps(a + k));
            _mm512_storeu_si512(d + k, (__m512i)h);
        }
        for (; k < K; ++k) d[k] = float_to_bf16(a[k]);
        if (K % 2) d[K] = 0;
    }
}
#endif

// Row blocks of at most kMaxRows, balanced (61 rows -> 6 x 6 + 5 x 5). Block b covers rows
// [row_block_start(b), row_block_start(b + 1)). Depends on M only.
inline int64_t row_blocks(int64_t M) { return (M + kMaxRows - 1) / kMaxRows; }
inline int64_t row_block_start(int64_t M, int64_t b) { return M * b / row_blocks(M); }

// The microtiles of column groups [g0, g1) (group g = panels 4g .. 4g+3) for every row block: calls
// tile(i0, mr, p0, np, bias_of_group, c, ldc_of_c) once per (group, row block), which runs the depth blocks
// into c. The last group's partial panel is computed into a local tile (so the kernels always write whole
// panels) and copied out; the bias is padded the same way. Shared by the fp32 and the bf16 products.
template <class Tile>
inline void for_each_microtile(int64_t g0, int64_t g1, int64_t M, int64_t N, int64_t P, const float* bias,
                               bool accumulate, float* C, int64_t ldc, Tile&& tile) {
    const int64_t RB = row_blocks(M);
    alignas(64) float local[kMaxRows * kGroupPanels * kPanel];
    alignas(64) float local_bias[kGroupPanels * kPanel];
    for (int64_t g = g0; g < g1; ++g) {
        const int64_t p0 = g * kGroupPanels, np = std::min(kGroupPanels, P - p0);
        const int64_t j0 = p0 * kPanel, nj = std::min(np * kPanel, N - j0);
        const bool edge = nj < np * kPanel;  // the last group's last panel is partial: compute into `local`
        const float* gb = bias ? bias + j0 : nullptr;
        if (edge && bias) {
            std::memset(local_bias, 0, sizeof(local_bias));
            std::memcpy(local_bias, bias + j0, size_t(nj) * sizeof(float));
            gb = local_bias;
        }
        for (int64_t rb = 0; rb < RB; ++rb) {
            const int64_t i0 = row_block_start(M, rb), mr = row_block_start(M, rb + 1) - i0;
            float* c = C + i0 * ldc + j0;
            int64_t cl = ldc;
            if (edge) {
                std::memset(local, 0, sizeof(local));
                if (accumulate)
                    for (int64_t i = 0; i < mr; ++i)
                        std::memcpy(local + i * np * kPanel, c + i * ldc, size_t(nj) * sizeof(float));
                c = local;
                cl = np * kPanel;
            }
            tile(i0, mr, p0, np, gb, c, cl);
            if (edge)
                for (int64_t i = 0; i < mr; ++i)
                    std::memcpy(C + (i0 + i) * ldc + j0, local + i * np * kPanel, size_t(nj) * sizeof(float));
        }
    }
}

// Columns groups [g0, g1) of the product, every row block, every depth block (fp32 weights).
inline void packed_groups(KernelPath path, int64_t g0, int64_t g1, int64_t M, const float* A, int64_t lda,
                          const PackedWeights& W, const float* bias, bool accumulate, float* C, int64_t ldc) {
#if SPARSEPOSE_X86_KERNELS
    const int64_t K = W.K;
    const float* panels = W.panels();
    for_each_microtile(g0, g1, M, W.N, W.panel_count(), bias, accumulate, C, ldc,
                       [&](int64_t i0, int64_t mr, int64_t p0, int64_t np, const float* gb, float* c, int64_t cl) {
                           for (int64_t k0 = 0; k0 < K; k0 += kDepthBlock) {
                               const int64_t kc = std::min(kDepthBlock, K - k0);
                               const TileInit init = depth_block_init(k0 == 0, accumulate, gb);
                               const float* a = A + i0 * lda + k0;
                               const float* b = panels + p0 * K * kPanel + k0 * kPanel;
                               if (path == KernelPath::avx512) {
                                   avx512_kernel(mr, np)(kc, a, lda, b, K * kPanel, init, gb, c, cl);
                               } else {
                                   const MicroAvx2 f = avx2_kernel(mr);
                                   for (int64_t q = 0; q < np; ++q)
                                       f(kc, a, lda, b + q * K * kPanel, init, gb ? gb + q * kPanel : nullptr,
                                         c + q * kPanel, cl);
                               }
                           }
                       });
#else
    (void)path, (void)g0, (void)g1, (void)M, (void)A, (void)lda, (void)W, (void)bias, (void)accumulate, (void)C,
        (void)ldc;
#endif
}

// packed_groups for bf16 weights: A2 = A as bf16 pairs [M, Kp] (rows_to_bf16_pairs); depth blocks of
// kDepthBlock / 2 pairs.
inline void packed_groups_bf16(int64_t g0, int64_t g1, int64_t M, const uint32_t* A2, const PackedWeights& W,
                               const float* bias, bool accumulate, float* C, int64_t ldc) {
#if SPARSEPOSE_X86_KERNELS
    const int64_t Kp = W.pair_count(), pair_block = kDepthBlock / 2;
    const uint16_t* panels = W.panels_bf16();
    for_each_microtile(g0, g1, M, W.N, W.panel_count(), bias, accumulate, C, ldc,
                       [&](int64_t i0, int64_t mr, int64_t p0, int64_t np, const float* gb, float* c, int64_t cl) {
                           for (int64_t q0 = 0; q0 < Kp; q0 += pair_block) {
                               const int64_t qc = std::min(pair_block, Kp - q0);
                               const TileInit init = depth_block_init(q0 == 0, accumulate, gb);
                               bf16_kernel(mr, np)(qc, A2 + i0 * Kp + q0, Kp, panels + (p0 * Kp + q0) * 2 * kPanel,
                                                   Kp * 2 * kPanel, init, gb, c, cl);
                           }
                       });
#else
    (void)g0, (void)g1, (void)M, (void)A2, (void)W, (void)bias, (void)accumulate, (void)C, (void)ldc;
#endif
}

// The calling thread's buffer for A as bf16 pairs; grows to the largest product seen, then allocates no more.
inline std::vector<uint32_t>& bf16_pair_buffer() {
    thread_local std::vector<uint32_t> buffer;
    return buffer;
}

}  // namespace detail

// C [M, N] = A [M, K] W^T (+ bias [N]) (+ C when accumulate). W packed by pack_weights. C must not alias A.
// path: the kernel path (default: kernel_path()). Throws on a shape mismatch, naming the sizes.
inline void gemm_packed(int64_t M, const float* A, int64_t lda, const PackedWeights& W, const float* bias,
                        bool accumulate, float* C, int64_t ldc, KernelPath path = kernel_path()) {
    if (W.empty()) fail("gemm_packed: the weight was never packed (pack_weights)");
    if (M < 0 || lda < W.K || ldc < W.N || (M > 0 && (A == nullptr || C == nullptr)))
        fail("gemm_packed: A [", M, ", ", W.K, "] (lda ", lda, ") times packed W^T [", W.K, ", ", W.N, "] into C (ldc ",
             ldc, "): bad size, stride or null pointer");
    if (M == 0) return;
    if (W.precision == Precision::bf16) {
        if (!cpu_supports_bf16() || path != KernelPath::avx512) require_bf16(path, "gemm_packed");
        if (bias && accumulate) {
            for (int64_t i = 0; i < M; ++i)
                for (int64_t j = 0; j < W.N; ++j) C[i * ldc + j] += bias[j];
            bias = nullptr;
        }
        std::vector<uint32_t>& A2 = detail::bf16_pair_buffer();
        const size_t need = size_t(M * W.pair_count());
        if (A2.size() < need) A2.resize(need);
#if SPARSEPOSE_X86_KERNELS
        detail::rows_to_bf16_pairs(M, W.K, A, lda, A2.data());
#endif
        const uint32_t* a2 = A2.data();
        const int64_t groups = (W.panel_count() + kGroupPanels - 1) / kGroupPanels;
        const double work = double(M) * double(W.N) * double(W.K);
        const int threads = work >= 2 * kPackedParallelMinWork && groups > 1 && !in_parallel_region()
                                ? int(std::min<int64_t>(num_threads(), groups))
                                : 1;
        if (threads <= 1) {
            detail::packed_groups_bf16(0, groups, M, a2, W, bias, accumulate, C, ldc);
            return;
        }
        parallel_chunks(groups, threads, [&](int64_t g) {
            detail::packed_groups_bf16(g, g + 1, M, a2, W, bias, accumulate, C, ldc);
        });
        return;
    }
    if (path == KernelPath::portable || !cpu_supports(path)) {
        if (path != KernelPath::portable) require_kernel_path(path, "gemm_packed");
        if (M == 1) {  // Eigen's GEMV on maps: allocation-free (gemm's one-row path is not)
            gemv(W.N, W.K, W.source, W.ld, A, bias, accumulate, C);
            return;
        }
        if (bias && !accumulate)
            for (int64_t i = 0; i < M; ++i) std::copy(bias, bias + W.N, C + i * ldc);
        else if (bias)
            for (int64_t i = 0; i < M; ++i)
                for (int64_t j = 0; j < W.N; ++j) C[i * ldc + j] += bias[j];
        gemm<float>(false, true, M, W.N, W.K, 1.0f, A, lda, W.source, W.ld, bias || accumulate ? 1.0f : 0.0f, C, ldc);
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
        detail::packed_groups(path, 0, groups, M, A, lda, W, bias, accumulate, C, ldc);
        return;
    }
    // One chunk per 64-column group, claimed by whichever thread is free (core/thread_pool.hpp).
    parallel_chunks(groups, threads, [&](int64_t g) {
        detail::packed_groups(path, g, g + 1, M, A, lda, W, bias, accumulate, C, ldc);
    });
}

}  // namespace sparsepose::kernels
