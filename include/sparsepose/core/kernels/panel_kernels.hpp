#pragma once
// The microkernels over packed panels and the tiling that drives them: shared by the two GEMMs that use
// them, kernels::gemm_packed (packed_gemm.hpp: a weight packed once, when a model is loaded or once per
// optimizer step) and sparsepose::gemm (core/gemm.hpp: any float product, op(B) packed per call, the
// training path's products and the attention's).
//
// Shapes:  op(A): [M, K], stored [M, K] row-major (lda >= K) or, when TRANSPOSED, [K, M] (lda >= M)
//          op(B): [K, N], packed into PANELS of kPanel = 16 columns, each k-major:
//              panels[(p * K + k) * 16 + j] = op(B)[k, 16 p + j]       (zeros past column N - 1)
//          C:     [M, N] row-major (ldc >= N)
// One k step of a panel is 16 consecutive floats (one 64-byte line). pack_panels writes this layout from
// op(B) = B [K, N] or op(B) = B^T for B stored [N, K] (PyTorch's weight layout, y = x W^T).
//
// Microkernels (register blocking; MR rows of op(A) broadcast against NV panels):
//   AVX-512: MR <= 6 rows x NV <= 4 panels (64 columns): 24 zmm accumulators + 4 panel loads + 1 broadcast
//            out of 32 registers.
//   AVX2:    MR <= 6 rows x 1 panel (two ymm): 12 accumulators + 2 loads + 1 broadcast out of 16.
//   AVX512_BF16: the bf16 twin of the AVX-512 kernel (packed_gemm.hpp's bf16 weights).
// A transposed op(A) costs nothing extra: a microtile then broadcasts MR consecutive floats of one stored
// row of A per k step instead of one float from each of MR rows.
// Row blocks: M is cut into ceil(M / 6) balanced blocks (61 rows -> 6 x 6 + 5 x 5), so no block runs
// nearly empty. K is walked in blocks of kDepthBlock (the 64-column panel block of kDepthBlock depths,
// 64 KB, stays in L2 and mostly L1 while the row blocks pass over it); C accumulates in memory across
// depth blocks.
// No _ref of its own: these are the insides of two public products, each tested against its plain loop,
// gemm_ref (core/gemm.hpp) and gemm_packed_ref (packed_gemm.hpp); the two layouts written here are checked
// element by element in tests/test_core_kernels.cpp.
// Determinism: the element C[i, j] is computed by the one microtile holding row block (i) and column
// group (j), over the same depth blocks in the same order, whichever thread runs that tile; callers split
// work by column groups and row blocks only, so results never depend on the thread count.
// Prefetch (pre-packed weights only): the row blocks of a column group read its panels from L2 after the
// first one brought them in; but a model's weights (32 MB in bf16, 64 MB in fp32 at paper size) do not
// stay in the caches between frames, so that first row block waited on memory for the whole group
// (bench/README.md: a 61-row product cycling over 32 MB of weights ran 15-20 % below the same product on
// one cache-resident weight). So while it computes group g, each microtile also prefetches (into L2) its
// share of the group the thread computes NEXT: row block b of B prefetches lines [b L / B, (b + 1) L / B)
// of that group's L lines, one line per depth step, spread over the whole group's work. Prefetches change
// no value.
#include <algorithm>
#include <cstdint>
#include <cstring>

#include "bf16.hpp"
#include "cpu.hpp"

namespace sparsepose::kernels {

inline constexpr int64_t kPanel = 16;        // output columns per packed panel
inline constexpr int64_t kGroupPanels = 4;   // panels per AVX-512 microtile (64 columns)
inline constexpr int64_t kMaxRows = 6;       // rows of A per microtile
inline constexpr int64_t kDepthBlock = 256;  // depth (K) per pass over C

inline int64_t panel_count(int64_t N) { return (N + kPanel - 1) / kPanel; }
inline int64_t group_count(int64_t N) { return (panel_count(N) + kGroupPanels - 1) / kGroupPanels; }
// Floats of a packed op(B) [K, N] (without the alignment slack).
inline int64_t packed_floats(int64_t K, int64_t N) { return panel_count(N) * K * kPanel; }

// op(B) [K, N] -> panels (layout at the top), every value times `scale` (gemm folds its alpha in here).
// trans: B is stored [N, K] (row stride ldb >= K) and op(B) = B^T; else B is stored [K, N] (ldb >= N).
inline void pack_panels(bool trans, int64_t K, int64_t N, const float* B, int64_t ldb, float scale, float* dst) {
    const int64_t P = panel_count(N);
    for (int64_t p = 0; p < P; ++p) {
        float* panel = dst + p * K * kPanel;
        const int64_t j0 = p * kPanel, nj = std::min(kPanel, N - j0);
        if (trans) {  // column j of op(B) is row j0 + j of B; 16 x 16 tiles, so reads and writes stay in L1
            for (int64_t k0 = 0; k0 < K; k0 += kPanel) {
                const int64_t kc = std::min(kPanel, K - k0);
                for (int64_t j = 0; j < kPanel; ++j) {
                    if (j < nj) {
                        const float* row = B + (j0 + j) * ldb + k0;
                        for (int64_t k = 0; k < kc; ++k) panel[(k0 + k) * kPanel + j] = scale * row[k];
                    } else {
                        for (int64_t k = 0; k < kc; ++k) panel[(k0 + k) * kPanel + j] = 0.0f;
                    }
                }
            }
        } else {  // one k step of the panel is a contiguous piece of row k of B
            for (int64_t k = 0; k < K; ++k) {
                const float* row = B + k * ldb + j0;
                float* out = panel + k * kPanel;
                for (int64_t j = 0; j < nj; ++j) out[j] = scale * row[j];
                for (int64_t j = nj; j < kPanel; ++j) out[j] = 0.0f;
            }
        }
    }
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

// What a microtile prefetches (see the top of this file): `lines` consecutive 64-byte lines from `start`,
// one per depth step (as many as the tile has steps). Empty: none.
struct PrefetchLines {
    const char* start = nullptr;
    int64_t lines = 0;
};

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

// op(A)[i, k]: A[i * lda + k], or A[k * lda + i] when op(A) is A^T.
template <bool TA>
inline const float* lhs_at(const float* A, int64_t lda, int64_t i, int64_t k) {
    return TA ? A + k * lda + i : A + i * lda + k;
}

// AVX-512 microtile: C[0:MR, 0:16 NV] (init) += op(A)[0:MR, 0:kc] * panels (NV panels at stride pstride floats),
// prefetching the first pf.lines lines of pf.start into L2 on the way (one per depth step, at most kc).
template <int MR, int NV, bool TA>
__attribute__((target("avx512f,avx512bw,avx512vl,fma"))) void micro_avx512(int64_t kc, const float* A, int64_t lda,
                                                                        const float* B, int64_t pstride, TileInit init,
                                                                        const float* bias, float* C, int64_t ldc,
                                                                        PrefetchLines pf) {
    __m512 acc[MR][NV];
    start_tile<MR, NV>(acc, init, bias, C, ldc);
    for (int64_t k = 0; k < kc; ++k) {
        if (k < pf.lines) _mm_prefetch(pf.start + 64 * k, _MM_HINT_T1);
        __m512 b[NV];
        for (int v = 0; v < NV; ++v) b[v] = _mm512_loadu_ps(B + v * pstride + k * 16);
        for (int i = 0; i < MR; ++i) {
            const __m512 a = _mm512_set1_ps(*lhs_at<TA>(A, lda, i, k));
            for (int v = 0; v < NV; ++v) acc[i][v] = _mm512_fmadd_ps(a, b[v], acc[i][v]);
        }
    }
    store_tile<MR, NV>(acc, C, ldc);
}

// AVX2 microtile: C[0:MR, 0:16] (init) += op(A)[0:MR, 0:kc] * one panel.
template <int MR, bool TA>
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
            const __m256 a = _mm256_broadcast_ss(lhs_at<TA>(A, lda, i, k));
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
                             int64_t, PrefetchLines);
using MicroAvx2 = void (*)(int64_t, const float*, int64_t, const float*, TileInit, const float*, float*, int64_t);

// The microkernel tables: pick_microkernel<F>(mr, nv) returns F<MR, NV>::fn for 1 <= mr <= 6 rows,
// 1 <= nv <= 4 panels.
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
    static constexpr Fn fn = &micro_avx512<MR, NV, false>;
};
template <int MR, int NV>
struct Avx512MicroTransposedA {
    using Fn = MicroAvx512;
    static constexpr Fn fn = &micro_avx512<MR, NV, true>;
};
template <int MR, int NV>
struct Avx2Micro {  // one panel per call: NV is ignored
    using Fn = MicroAvx2;
    static constexpr Fn fn = &micro_avx2<MR, false>;
};
template <int MR, int NV>
struct Avx2MicroTransposedA {
    using Fn = MicroAvx2;
    static constexpr Fn fn = &micro_avx2<MR, true>;
};
inline MicroAvx512 avx512_kernel(int64_t mr, int64_t nv, bool trans_a) {
    return trans_a ? pick_microkernel<Avx512MicroTransposedA>(mr, nv) : pick_microkernel<Avx512Micro>(mr, nv);
}
inline MicroAvx2 avx2_kernel(int64_t mr, bool trans_a) {
    return trans_a ? pick_microkernel<Avx2MicroTransposedA>(mr, 1) : pick_microkernel<Avx2Micro>(mr, 1);
}

// AVX512_BF16 microtile: C[0:MR, 0:16 NV] (init) += A2[0:MR, 0:kpc] * bf16 panels, A2 holding bf16 PAIRS
// (row stride lda pairs), each panel pstride bf16 values apart. One vdpbf16ps adds two depths per lane.
// Prefetches the first pf.lines lines of pf.start into L2 on the way (one per pair step, at most kpc).
template <int MR, int NV>
__attribute__((target("avx512f,avx512bw,avx512vl,avx512bf16,fma"))) void micro_bf16(
    int64_t kpc, const uint32_t* A2, int64_t lda, const uint16_t* B, int64_t pstride, TileInit init, const float* bias,
    float* C, int64_t ldc, PrefetchLines pf) {
    __m512 acc[MR][NV];
    start_tile<MR, NV>(acc, init, bias, C, ldc);
    for (int64_t kp = 0; kp < kpc; ++kp) {
        if (kp < pf.lines) _mm_prefetch(pf.start + 64 * kp, _MM_HINT_T1);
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
                           int64_t, PrefetchLines);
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

// Which column group the tiles of a product prefetch (see the top of this file). Off by default:
// sparsepose::gemm's panels were packed by the same call and are in cache. On: while computing group g of
// a range [g0, g1), group g + 1, and after the range's last group `after` (the group the thread is
// expected to compute next, or -1 when unknown; ignored outside the product's groups).
struct GroupPrefetch {
    bool enabled = false;
    int64_t after = -1;
};

// The microtiles of column groups [g0, g1) (group g = panels 4g .. 4g+3) and row blocks [r0, r1): calls
// tile(i0, mr, p0, np, bias_of_group, c, ldc_of_c, prefetch) once per (group, row block), which runs the
// depth blocks into c and prefetches `prefetch` on the way: its share of the next group's panels (each
// panel_bytes long from `panels`; nothing unless pf.enabled). The last group's partial panel is computed
// into a local tile (so the kernels always write whole panels) and copied out; the bias is padded the same
// way. Shared by the fp32 and the bf16 products.
template <class Tile>
inline void for_each_microtile(int64_t g0, int64_t g1, int64_t r0, int64_t r1, int64_t M, int64_t N,
                               const float* bias, bool accumulate, float* C, int64_t ldc, const void* panels,
                               int64_t panel_bytes, GroupPrefetch pf, Tile&& tile) {
    const int64_t P = panel_count(N), groups = group_count(N);
    alignas(64) float local[kMaxRows * kGroupPanels * kPanel];
    alignas(64) float local_bias[kGroupPanels * kPanel];
    for (int64_t g = g0; g < g1; ++g) {
        const int64_t p0 = g * kGroupPanels, np = std::min(kGroupPanels, P - p0);
        // The next group's panels, as 64-byte lines (each panel is whole lines: 16 floats or 32 bf16 per step).
        const int64_t next = !pf.enabled ? -1 : g + 1 < g1 ? g + 1 : pf.after;
        const bool prefetch = next >= 0 && next < groups && next != g;
        const int64_t next_p0 = next * kGroupPanels;
        const int64_t next_lines = prefetch ? std::min(kGroupPanels, P - next_p0) * panel_bytes / 64 : 0;
        const char* next_start = prefetch ? static_cast<const char*>(panels) + next_p0 * panel_bytes : nullptr;
        const int64_t j0 = p0 * kPanel, nj = std::min(np * kPanel, N - j0);
        const bool edge = nj < np * kPanel;  // the last group's last panel is partial: compute into `local`
        const float* gb = bias ? bias + j0 : nullptr;
        if (edge && bias) {
            std::memset(local_bias, 0, sizeof(local_bias));
            std::memcpy(local_bias, bias + j0, size_t(nj) * sizeof(float));
            gb = local_bias;
        }
        for (int64_t rb = r0; rb < r1; ++rb) {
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
            PrefetchLines share;  // row block rb's share of the next group's lines
            if (prefetch) {
                const int64_t lo = next_lines * (rb - r0) / (r1 - r0), hi = next_lines * (rb - r0 + 1) / (r1 - r0);
                share = {next_start + 64 * lo, hi - lo};
            }
            tile(i0, mr, p0, np, gb, c, cl, share);
            if (edge)
                for (int64_t i = 0; i < mr; ++i)
                    std::memcpy(C + (i0 + i) * ldc + j0, local + i * np * kPanel, size_t(nj) * sizeof(float));
        }
    }
}

// How op(A) [M, K] is stored for panel_product:
//   rows        A [M, K] row-major, row stride lda
//   transposed  A [K, M] row-major (op(A) = A^T), row stride lda
//   row_blocks  packed by pack_row_blocks: row block b (rows i0 .. i0 + mr - 1) at A + i0 K, k-major, mr floats
//               per k step (lda unused). gemm packs a transposed op(A) this way: read in place, a microtile
//               touches a new cache line per k step for 6 useful floats, and the weight-gradient products
//               (dW = g^T x, the depth is the batch) ran at 65 % of the FMA peak instead of 93 %.
enum class LhsLayout { rows, transposed, row_blocks };

// One row block of MR rows: out[k * MR + i] = A[k * lda + i] (MR a constant, so the copy is unrolled).
template <int MR>
inline void pack_row_block(int64_t K, const float* A, int64_t lda, float* out) {
    for (int64_t k = 0; k < K; ++k)
        for (int i = 0; i < MR; ++i) out[k * MR + i] = A[k * lda + i];
}

// Row blocks [r0, r1) of op(A) = A^T (A stored [K, M], row stride lda) into the row_blocks layout at dst.
inline void pack_row_blocks(int64_t M, int64_t K, const float* A, int64_t lda, int64_t r0, int64_t r1, float* dst) {
    for (int64_t rb = r0; rb < r1; ++rb) {
        const int64_t i0 = row_block_start(M, rb), mr = row_block_start(M, rb + 1) - i0;
        float* out = dst + i0 * K;
        const float* src = A + i0;
        switch (mr) {
            case 1: pack_row_block<1>(K, src, lda, out); break;
            case 2: pack_row_block<2>(K, src, lda, out); break;
            case 3: pack_row_block<3>(K, src, lda, out); break;
            case 4: pack_row_block<4>(K, src, lda, out); break;
            case 5: pack_row_block<5>(K, src, lda, out); break;
            default: pack_row_block<6>(K, src, lda, out); break;
        }
    }
}

// Column groups [g0, g1) x row blocks [r0, r1) of C [M, N] (init) += op(A) [M, K] * panels (fp32, pack_panels
// layout), every depth block, on the AVX-512 or the AVX2 microkernels. `bias` (or null) starts C unless
// `accumulate`; with both, the caller has added the bias to C already. pf: the weight prefetch (AVX-512
// path; see GroupPrefetch).
inline void panel_product(KernelPath path, LhsLayout layout, int64_t g0, int64_t g1, int64_t r0, int64_t r1, int64_t M,
                          int64_t N, int64_t K, const float* A, int64_t lda, const float* panels, const float* bias,
                          bool accumulate, float* C, int64_t ldc, GroupPrefetch pf = {}) {
#if SPARSEPOSE_X86_KERNELS
    for_each_microtile(g0, g1, r0, r1, M, N, bias, accumulate, C, ldc, panels, K * kPanel * int64_t(sizeof(float)), pf,
                       [&](int64_t i0, int64_t mr, int64_t p0, int64_t np, const float* gb, float* c, int64_t cl,
                           PrefetchLines share) {
                           const bool ta = layout != LhsLayout::rows;
                           const int64_t la = layout == LhsLayout::row_blocks ? mr : lda;
                           const MicroAvx512 f512 = path == KernelPath::avx512 ? avx512_kernel(mr, np, ta) : nullptr;
                           const MicroAvx2 f2 = path == KernelPath::avx512 ? nullptr : avx2_kernel(mr, ta);
                           for (int64_t k0 = 0; k0 < K; k0 += kDepthBlock) {
                               const int64_t kc = std::min(kDepthBlock, K - k0);
                               const TileInit init = depth_block_init(k0 == 0, accumulate, gb);
                               const float* a = layout == LhsLayout::rows         ? A + i0 * lda + k0
                                                : layout == LhsLayout::transposed ? A + k0 * lda + i0
                                                                                  : A + i0 * K + k0 * mr;
                               const float* b = panels + p0 * K * kPanel + k0 * kPanel;
                               if (f512) {
                                   f512(kc, a, la, b, K * kPanel, init, gb, c, cl, share);
                                   share.start += 64 * std::min(kc, share.lines);  // the rest in later depth blocks
                                   share.lines -= std::min(kc, share.lines);
                               } else {
                                   for (int64_t q = 0; q < np; ++q)
                                       f2(kc, a, la, b + q * K * kPanel, init, gb ? gb + q * kPanel : nullptr,
                                          c + q * kPanel, cl);
                               }
                           }
                       });
#else
    (void)path, (void)layout, (void)g0, (void)g1, (void)r0, (void)r1, (void)M, (void)N, (void)K, (void)A, (void)lda,
        (void)panels, (void)bias, (void)accumulate, (void)C, (void)ldc, (void)pf;
#endif
}

}  // namespace detail

}  // namespace sparsepose::kernels
