#pragma once
// The multi-layer LSTM as ONE fused op for the whole stack (all layers, all time steps), with a
// hand-written backward through time. The module (lstm.hpp) holds the parameters and calls it.
//
// Shapes (batch first; PyTorch's nn.LSTM layout and gate order i, f, g, o):
//   x: [B, T, I]     h0, c0: [L, B, H] (optional: undefined = zeros)
//   layer l: w_ih [4H, I_l] (I_0 = I, else H), w_hh [4H, H], b_ih [4H], b_hh [4H] (both biases optional)
//   -> y: [B, T, H] (every step of the last layer), h_n, c_n: [L, B, H] (the last step of every layer)
// Per layer and step (Hochreiter & Schmidhuber; PyTorch's nn.LSTM documentation):
//   [i f g o] = x_t W_ih^T + b_ih + h_{t-1} W_hh^T + b_hh          (one [4H] row per batch element)
//   i, f, o = sigmoid(.), g = tanh(.);  c_t = f c_{t-1} + i g;  h_t = o tanh(c_t)
// The input of layer l > 0 is layer l-1's output, through dropout (p, inverted scaling) in training.
//
// Forward, per layer: the input projection of ALL steps is one GEMM  Gx [B*T, 4H] = X W_ih^T (cut into
// the same chunks as the recurrence when it runs on several threads); then each
// step adds h_{t-1} W_hh^T into its rows and one fused element-wise pass turns them into the gate
// activations (kept in place for backward) and writes c_t and h_t.
// Backward, per layer from the top: one reverse loop over t computes dG_t [B, 4H] (element-wise) and
// dh_{t-1} = dG_t W_hh, dc_{t-1} = dc_t f; then three GEMMs over all steps:
//   dW_ih += dG^T X,  dW_hh += dG^T H_prev,  dX = dG W_ih,  and db_ih = db_hh += column sums of dG.
// Threads: one OpenMP region per layer recurrence, over shape-only chunks (see LstmPlan): blocks of batch
// rows (no synchronisation), or for batch 1 blocks of hidden units with one barrier per step. No reduction
// crosses chunks, so results are bit-identical at any thread count.
#include <atomic>
#include <cmath>
#include <cstdint>
#include <memory>
#include <thread>
#include <vector>

#include "../core/gemm.hpp"
#include "../core/kernels/lstm_cell.hpp"
#include "../core/parallel.hpp"
#include "../core/ops/dropout.hpp"
#include "../core/rng.hpp"
#include "../core/tape.hpp"

namespace sparsepose::nn {

template <class T>
struct LstmWeights {
    Var<T> w_ih;  // [4H, I_l]
    Var<T> w_hh;  // [4H, H]
    Var<T> b_ih;  // [4H] or undefined
    Var<T> b_hh;  // [4H] or undefined
};

template <class T>
struct LstmResult {
    Var<T> y;    // [B, T, H]
    Var<T> h_n;  // [L, B, H]
    Var<T> c_n;  // [L, B, H]
};

namespace detail {

// How a recurrence is cut into CHUNKS: blocks of batch rows (no synchronisation between them), or, for
// fewer rows than chunks (batch 1), blocks of hidden units (each chunk its rows of all four gates; one
// barrier per step). The chunks depend on the shape only, never on the thread count, and each chunk is
// always computed by the same kernel calls; threads take contiguous ranges of chunks. So results are
// bit-identical at any thread count.
struct LstmPlan {
    int64_t chunks = 1;
    bool by_units = false;
    int64_t step = 0;  // rows or units per chunk (the last may be shorter)
    int threads = 1;

    // Batch rows [b0, b1) and units [u0, u1) of chunk c.
    void chunk(int64_t c, int64_t B, int64_t H, int64_t& b0, int64_t& b1, int64_t& u0, int64_t& u1) const {
        b0 = 0, b1 = B, u0 = 0, u1 = H;
        if (chunks == 1) return;
        int64_t& lo = by_units ? u0 : b0;
        int64_t& hi = by_units ? u1 : b1;
        const int64_t n = by_units ? H : B;
        lo = std::min(n, c * step);
        hi = std::min(n, (c + 1) * step);
    }
    // Chunks [first, last) of thread tid of nt.
    void range(int tid, int nt, int64_t& first, int64_t& last) const {
        first = chunks * tid / nt;
        last = chunks * (tid + 1) / nt;
    }
};

inline constexpr int64_t kLstmMaxChunks = 4;
inline constexpr double kLstmParallelMinWork = 32768;  // multiply-adds of one step's recurrent product

inline LstmPlan lstm_plan(int64_t B, int64_t H) {
    LstmPlan p;
    if (double(B) * 4 * H * H < kLstmParallelMinWork) return p;
    if (B >= 2) {
        p.chunks = std::min<int64_t>(B, kLstmMaxChunks);
        p.step = (B + p.chunks - 1) / p.chunks;
        p.chunks = (B + p.step - 1) / p.step;
    } else if (H >= 64) {
        p.by_units = true;
        p.chunks = std::min<int64_t>(H / 32, kLstmMaxChunks >= 2 ? 2 : 1);
        p.step = ((H + p.chunks - 1) / p.chunks + 15) / 16 * 16;  // multiples of 16 units (64-byte lines)
        p.chunks = (H + p.step - 1) / p.step;
    }
    if (!in_parallel_region()) p.threads = static_cast<int>(std::min<int64_t>(num_threads(), p.chunks));
    return p;
}

// A sense-reversing spin barrier for the threads of one region. The recurrence meets once per step
// (batch 1, unit chunks), and on this 2-vCPU VM libgomp's barrier costs about 1.5 us against 0.3 us for
// this one (measured, 2 threads), which is a third of a 128-unit step. Waiters spin with a pause hint and
// yield to the OS after a while, so an oversubscribed machine still makes progress.
class SpinBarrier {
public:
    void reset(int n) {
        n_ = n;
        count_.store(0, std::memory_order_relaxed);
        sense_.store(0, std::memory_order_relaxed);
    }
    // `local` is the calling thread's own sense flag (starts at 0).
    void wait(int& local) {
        local ^= 1;
        if (count_.fetch_add(1, std::memory_order_acq_rel) == n_ - 1) {
            count_.store(0, std::memory_order_relaxed);
            sense_.store(local, std::memory_order_release);
            return;
        }
        for (uint32_t spins = 0; sense_.load(std::memory_order_acquire) != local; ++spins) {
            if (spins < (1u << 14)) {
                cpu_relax();
            } else {
                std::this_thread::yield();
            }
        }
    }

private:
    static void cpu_relax() {
#if defined(__x86_64__) || defined(__i386__)
        __builtin_ia32_pause();
#elif defined(__aarch64__)
        asm volatile("yield");
#endif
    }
    alignas(64) std::atomic<int> count_{0};
    alignas(64) std::atomic<int> sense_{0};
    int n_ = 1;
};

// What a thread of lstm_region uses to meet the others once per step.
struct LstmSync {
    SpinBarrier* barrier = nullptr;
    int sense = 0;
    void wait() {
        if (barrier) barrier->wait(sense);
    }
};

// Runs body(tid, nt, sync) on `threads` threads (one region), or inline (sync.wait() is then a no-op).
template <class F>
void lstm_region(int threads, F&& body) {
#ifdef _OPENMP
    if (threads > 1) {
        SpinBarrier barrier;
#pragma omp parallel num_threads(threads)
        {
            const int nt = omp_get_num_threads();
#pragma omp single
            barrier.reset(nt);
            // (the single construct ends with an OpenMP barrier: every thread sees the reset)
            LstmSync sync;
            if (nt > 1) sync.barrier = &barrier;
            body(omp_get_thread_num(), nt, sync);
        }
        return;
    }
#endif
    (void)threads;
    LstmSync sync;
    body(0, 1, sync);
}

template <class T>
using LstmArray = Eigen::Array<T, Eigen::Dynamic, 1>;

// One layer's forward over all steps.
template <class T>
struct LstmLayerForward {
    int64_t B = 0, T_ = 0, I = 0, H = 0;
    const T* x = nullptr;     // [B, T, I]
    const T* w_ih = nullptr;  // [4H, I]
    const T* w_hh = nullptr;  // [4H, H]
    const T* bias = nullptr;  // [4H] = b_ih + b_hh, or null
    const T* h0 = nullptr;    // [B, H] or null (zeros)
    const T* c0 = nullptr;    // [B, H] or null (zeros)
    T* gates = nullptr;       // [B, T, 4H] out: the gate activations i, f, g, o
    T* y = nullptr;           // [B, T, H] out
    T* c = nullptr;           // [B, T, H] out (every step), or null: only c_last is kept
    T* h_last = nullptr;      // [B, H] out
    T* c_last = nullptr;      // [B, H] out (and the running state when c is null)

    void run() const {
        const int64_t G4 = 4 * H, TT = T_;
        const LstmPlan plan = lstm_plan(B, H);
        // Input projection of every step at once: Gx [B*T, 4H] = X [B*T, I] W_ih^T. One GEMM; with several
        // chunks each chunk computes its own block of it (its batch rows, or its units' gate columns) inside
        // the region, which needs no synchronisation (a chunk only ever reads its own block of Gx).
        if (plan.chunks == 1) gemm<T>(false, true, B * TT, G4, I, T(1), x, I, w_ih, I, T(0), gates, G4);
        // Unit chunks: W_hh's rows of each chunk (its units of gates i, f, g, o) regrouped into one contiguous
        // [4 nu, H] block, so a step is ONE matrix-vector product per chunk into a small scratch row.
        std::vector<T> w_chunks;
        if (plan.by_units) {
            w_chunks.resize(static_cast<size_t>(G4 * H));
            for (int64_t ch = 0; ch < plan.chunks; ++ch) {
                int64_t b0, b1, u0, u1;
                plan.chunk(ch, B, H, b0, b1, u0, u1);
                for (int k = 0; k < 4; ++k)
                    std::copy(w_hh + (k * H + u0) * H, w_hh + (k * H + u1) * H,
                              w_chunks.begin() + (4 * u0 + k * (u1 - u0)) * H);
            }
        }
        lstm_region(plan.threads, [&](int tid, int nt, LstmSync& sync) {
            int64_t ch0, ch1;
            plan.range(tid, nt, ch0, ch1);
            std::vector<T> scratch(plan.by_units ? static_cast<size_t>(G4) : 0);
            for (int64_t ch = ch0; plan.chunks > 1 && ch < ch1; ++ch) {
                int64_t b0, b1, u0, u1;
                plan.chunk(ch, B, H, b0, b1, u0, u1);
                if (b1 <= b0 || u1 <= u0) continue;
                if (!plan.by_units)
                    gemm<T>(false, true, (b1 - b0) * TT, G4, I, T(1), x + b0 * TT * I, I, w_ih, I, T(0),
                            gates + b0 * TT * G4, G4);
                else
                    for (int k = 0; k < 4; ++k)
                        gemm<T>(false, true, B * TT, u1 - u0, I, T(1), x, I, w_ih + (k * H + u0) * I, I, T(0),
                                gates + k * H + u0, G4);
            }
            for (int64_t t = 0; t < TT; ++t) {
                for (int64_t ch = ch0; ch < ch1; ++ch) {
                    int64_t b0, b1, u0, u1;
                    plan.chunk(ch, B, H, b0, b1, u0, u1);
                    const int64_t nb = b1 - b0, nu = u1 - u0;
                    if (nb <= 0 || nu <= 0) continue;
                    // Recurrent product for the chunk: G_t += h_{t-1} W_hh^T (its rows of all 4 gates).
                    const T* hp = t > 0 ? y + (b0 * TT + t - 1) * H : (h0 ? h0 + b0 * H : nullptr);
                    const int64_t ldh = t > 0 ? TT * H : H;
                    const T* rec = nullptr;  // the recurrent product when computed apart (unit chunks)
                    if (hp && !plan.by_units) {
                        gemm<T>(false, true, nb, G4, H, T(1), hp, ldh, w_hh, H, T(1), gates + (b0 * TT + t) * G4,
                                TT * G4);
                    } else if (hp) {
                        // One batch row (unit chunks exist only for B = 1): a plain matrix-vector product
                        // scratch [4 nu] = W_chunk [4 nu, H] h_{t-1}, written with Eigen directly (Eigen never
                        // threads a GEMV; the shape is fixed per chunk, so so is the rounding).
                        using Vec = Eigen::Matrix<T, Eigen::Dynamic, 1>;
                        ConstMatrixMap<T> wc(w_chunks.data() + 4 * u0 * H, 4 * nu, H);
                        Eigen::Map<Vec>(scratch.data(), 4 * nu).noalias() = wc * Eigen::Map<const Vec>(hp, H);
                        rec = scratch.data();
                    }
                    for (int64_t b = b0; b < b1; ++b) {
                        const int64_t row = b * TT + t;
                        const T* cp = t > 0 ? (c ? c + (row - 1) * H : c_last + b * H) : (c0 ? c0 + b * H : nullptr);
                        T* co = c ? c + row * H : c_last + b * H;
                        kernels::lstm_cell(nu, H, gates + row * G4 + u0, bias ? bias + u0 : nullptr, rec, nu,
                                          cp ? cp + u0 : nullptr, co + u0, y + row * H + u0);
                    }
                }
                if (plan.by_units) sync.wait();
            }
        });
        for (int64_t b = 0; b < B; ++b) {
            std::copy(y + (b * TT + TT - 1) * H, y + (b * TT + TT) * H, h_last + b * H);
            if (c) std::copy(c + (b * TT + TT - 1) * H, c + (b * TT + TT) * H, c_last + b * H);
        }
    }
};

// One layer's backward over all steps (accumulates into every non-null gradient).
template <class T>
struct LstmLayerBackward {
    int64_t B = 0, T_ = 0, I = 0, H = 0;
    const T* x = nullptr;      // [B, T, I] the layer's input
    const T* w_ih = nullptr;   // [4H, I]
    const T* w_hh = nullptr;   // [4H, H]
    const T* h0 = nullptr;     // [B, H] or null
    const T* c0 = nullptr;     // [B, H] or null
    const T* gates = nullptr;  // [B, T, 4H] activations from the forward
    const T* c = nullptr;      // [B, T, H] cell states
    const T* y = nullptr;      // [B, T, H] outputs h_t
    const T* dy = nullptr;     // [B, T, H] gradient of the outputs (or null)
    const T* dh_n = nullptr;   // [B, H] gradient of the last h (or null)
    const T* dc_n = nullptr;   // [B, H] gradient of the last c (or null)
    T* dG = nullptr;           // [B, T, 4H] workspace
    T* dh0 = nullptr;          // [B, H] accumulate, or null
    T* dc0 = nullptr;          // [B, H] accumulate, or null
    T* dx = nullptr;           // [B, T, I] ASSIGNED (not accumulated), or null
    T* gw_ih = nullptr;        // [4H, I] accumulate, or null
    T* gw_hh = nullptr;        // [4H, H] accumulate, or null
    T* gb_ih = nullptr;        // [4H] accumulate, or null
    T* gb_hh = nullptr;        // [4H] accumulate, or null

    void run() const {
        using A = LstmArray<T>;
        using CA = Eigen::Map<const A>;
        const int64_t G4 = 4 * H, TT = T_;
        std::vector<T> dh(static_cast<size_t>(B * H), T(0)), dc(static_cast<size_t>(B * H), T(0));
        if (dh_n) std::copy(dh_n, dh_n + B * H, dh.begin());
        if (dc_n) std::copy(dc_n, dc_n + B * H, dc.begin());
        const LstmPlan plan = lstm_plan(B, H);
        lstm_region(plan.threads, [&](int tid, int nt, LstmSync& sync) {
            int64_t ch0, ch1;
            plan.range(tid, nt, ch0, ch1);
            for (int64_t t = TT - 1; t >= 0; --t) {
                for (int64_t ch = ch0; ch < ch1; ++ch) {
                    int64_t b0, b1, u0, u1;
                    plan.chunk(ch, B, H, b0, b1, u0, u1);
                    const int64_t nu = u1 - u0;
                    if (b1 <= b0 || nu <= 0) continue;
                    for (int64_t b = b0; b < b1; ++b) {
                        const int64_t row = b * TT + t;
                        const T* gr = gates + row * G4 + u0;
                        CA i(gr, nu), f(gr + H, nu), g(gr + 2 * H, nu), o(gr + 3 * H, nu);
                        Eigen::Map<A> dhm(dh.data() + b * H + u0, nu), dcm(dc.data() + b * H + u0, nu);
                        if (dy) dhm += CA(dy + row * H + u0, nu);
                        const A tc = CA(c + row * H + u0, nu).tanh();
                        // dc_t = carried dc + dh o (1 - tanh^2 c_t)
                        dcm += dhm * o * (T(1) - tc * tc);
                        T* dg = dG + row * G4 + u0;
                        Eigen::Map<A>(dg, nu) = dcm * g * i * (T(1) - i);  // d pre-activation of i
                        const T* cp = t > 0 ? c + (row - 1) * H + u0 : (c0 ? c0 + b * H + u0 : nullptr);
                        if (cp)
                            Eigen::Map<A>(dg + H, nu) = dcm * CA(cp, nu) * f * (T(1) - f);
                        else
                            Eigen::Map<A>(dg + H, nu).setZero();
                        Eigen::Map<A>(dg + 2 * H, nu) = dcm * i * (T(1) - g * g);
                        Eigen::Map<A>(dg + 3 * H, nu) = dhm * tc * o * (T(1) - o);
                        dcm *= f;  // dc_{t-1}
                    }
                }
                if (plan.by_units) sync.wait();
                // dh_{t-1} [chunk rows, chunk units] = dG_t [chunk rows, all 4H] W_hh [4H, chunk units]
                for (int64_t ch = ch0; ch < ch1; ++ch) {
                    int64_t b0, b1, u0, u1;
                    plan.chunk(ch, B, H, b0, b1, u0, u1);
                    if (b1 <= b0 || u1 <= u0) continue;
                    gemm<T>(false, false, b1 - b0, u1 - u0, G4, T(1), dG + (b0 * TT + t) * G4, TT * G4, w_hh + u0, H,
                            T(0), dh.data() + b0 * H + u0, H);
                }
            }
        });
        if (dh0)
            for (int64_t k = 0; k < B * H; ++k) dh0[k] += dh[static_cast<size_t>(k)];
        if (dc0)
            for (int64_t k = 0; k < B * H; ++k) dc0[k] += dc[static_cast<size_t>(k)];
        const int64_t rows = B * TT;
        if (gw_ih) gemm<T>(true, false, G4, I, rows, T(1), dG, G4, x, I, T(1), gw_ih, I);
        if (gw_hh) {
            // H_prev [B*T, H]: row (b, t) holds h_{t-1} (h0 at t = 0).
            std::vector<T> hprev(static_cast<size_t>(rows * H), T(0));
            for (int64_t b = 0; b < B; ++b) {
                if (h0) std::copy(h0 + b * H, h0 + (b + 1) * H, hprev.begin() + b * TT * H);
                if (TT > 1) std::copy(y + b * TT * H, y + (b * TT + TT - 1) * H, hprev.begin() + (b * TT + 1) * H);
            }
            gemm<T>(true, false, G4, H, rows, T(1), dG, G4, hprev.data(), H, T(1), gw_hh, H);
        }
        if (gb_ih || gb_hh) {
            ConstMatrixMap<T> m(dG, rows, G4);
            Eigen::Matrix<T, 1, Eigen::Dynamic> s = m.colwise().sum();
            if (gb_ih) Eigen::Map<Eigen::Matrix<T, 1, Eigen::Dynamic>>(gb_ih, G4) += s;
            if (gb_hh) Eigen::Map<Eigen::Matrix<T, 1, Eigen::Dynamic>>(gb_hh, G4) += s;
        }
        if (dx) gemm<T>(false, false, rows, I, G4, T(1), dG, G4, w_ih, I, T(0), dx, I);
    }
};

template <class T>
void validate_lstm(const Var<T>& x, const Var<T>& h0, const Var<T>& c0, const std::vector<LstmWeights<T>>& layers,
                   double dropout) {
    if (layers.empty()) fail("lstm: no layers");
    if (x.rank() != 3) fail("lstm: x must be [B, T, I] (batch first), got ", x.shape().str());
    const int64_t B = x.dim(0), TT = x.dim(1);
    if (B == 0 || TT == 0) fail("lstm: empty input ", x.shape().str(), " (needs at least one sequence and one step)");
    const int64_t L = static_cast<int64_t>(layers.size());
    int64_t H = 0;
    for (int64_t l = 0; l < L; ++l) {
        const LstmWeights<T>& w = layers[static_cast<size_t>(l)];
        if (!w.w_ih.defined() || !w.w_hh.defined()) fail("lstm: layer ", l, " has no weight_ih / weight_hh");
        if (w.w_hh.rank() != 2 || w.w_hh.dim(0) != 4 * w.w_hh.dim(1) || w.w_hh.dim(1) == 0)
            fail("lstm: weight_hh_l", l, " must be [4H, H], got ", w.w_hh.shape().str());
        if (l == 0) H = w.w_hh.dim(1);
        if (w.w_hh.dim(1) != H) fail("lstm: weight_hh_l", l, " ", w.w_hh.shape().str(), " does not match hidden size ", H);
        const int64_t I = l == 0 ? x.dim(2) : H;
        if (w.w_ih.shape() != Shape{4 * H, I})
            fail("lstm: weight_ih_l", l, " must be [4H, I] = [", 4 * H, ", ", I, "]", l == 0 ? " (I = x's last dim)" : "",
                 ", got ", w.w_ih.shape().str());
        if (w.b_ih.defined() != w.b_hh.defined())
            fail("lstm: layer ", l, " has only one of bias_ih / bias_hh (give both or neither)");
        if (w.b_ih.defined() && (w.b_ih.shape() != Shape{4 * H} || w.b_hh.shape() != Shape{4 * H}))
            fail("lstm: bias_ih_l", l, " and bias_hh_l", l, " must be [", 4 * H, "], got ", w.b_ih.shape().str(), " and ",
                 w.b_hh.shape().str());
    }
    for (const Var<T>* s : {&h0, &c0})
        if (s->defined() && s->shape() != Shape{L, B, H})
            fail("lstm: ", s == &h0 ? "h0" : "c0", " must be [num_layers, B, H] = [", L, ", ", B, ", ", H, "], got ",
                 s->shape().str());
    if (!(dropout >= 0.0 && dropout < 1.0)) fail("lstm: dropout ", dropout, " is outside [0, 1)");
}

}  // namespace detail

// op: lstm
// x: [B, T, I], h0/c0: [L, B, H] or undefined, layers: L weight sets -> {y [B, T, H], h_n, c_n [L, B, H]}
// dropout: between layers (not after the last), applied only when rng is given (training).
template <class T>
LstmResult<T> lstm(const Var<T>& x, const Var<T>& h0, const Var<T>& c0, const std::vector<LstmWeights<T>>& layers,
                   double dropout = 0.0, Rng* rng = nullptr) {
    detail::validate_lstm(x, h0, c0, layers, dropout);
    const int64_t B = x.dim(0), TT = x.dim(1), I0 = x.dim(2);
    const int64_t L = static_cast<int64_t>(layers.size());
    const int64_t H = layers[0].w_hh.dim(1), G4 = 4 * H;

    bool any = x.requires_grad() || h0.requires_grad() || c0.requires_grad();
    for (const auto& w : layers)
        any = any || w.w_ih.requires_grad() || w.w_hh.requires_grad() || w.b_ih.requires_grad() || w.b_hh.requires_grad();
    const bool record = grad_enabled() && any;
    const bool drop = dropout > 0.0 && rng != nullptr && L > 1;

    Tensor<T> y(Shape{B, TT, H}), hn(Shape{L, B, H}), cn(Shape{L, B, H});
    // Saved per layer when recording: the layer's input, gate activations, cell states, outputs, dropout mask.
    std::vector<Tensor<T>> X(static_cast<size_t>(L)), Gs(static_cast<size_t>(L)), Cs(static_cast<size_t>(L)),
        Ys(static_cast<size_t>(L)), masks(static_cast<size_t>(L));
    Tensor<T> gates_ws, ping, pong;
    if (!record) {
        gates_ws = Tensor<T>(Shape{B, TT, G4});
        if (L > 1) ping = Tensor<T>(Shape{B, TT, H});
        if (L > 2) pong = Tensor<T>(Shape{B, TT, H});
    }
    const T* input = x.value().data();
    Tensor<T> input_holder = x.value();
    for (int64_t l = 0; l < L; ++l) {
        const LstmWeights<T>& w = layers[static_cast<size_t>(l)];
        const size_t li = static_cast<size_t>(l);
        Tensor<T> bias;
        if (w.b_ih.defined()) {
            bias = Tensor<T>(Shape{G4});
            bias.array() = w.b_ih.value().array() + w.b_hh.value().array();
        }
        detail::LstmLayerForward<T> f;
        f.B = B;
        f.T_ = TT;
        f.I = l == 0 ? I0 : H;
        f.H = H;
        f.x = input;
        f.w_ih = w.w_ih.value().data();
        f.w_hh = w.w_hh.value().data();
        f.bias = bias.defined() ? bias.data() : nullptr;
        f.h0 = h0.defined() ? h0.value().data() + l * B * H : nullptr;
        f.c0 = c0.defined() ? c0.value().data() + l * B * H : nullptr;
        Tensor<T> yl = l == L - 1 ? y : (record ? Tensor<T>(Shape{B, TT, H}) : (l % 2 == 0 ? ping : pong));
        if (record) {
            X[li] = input_holder;
            Gs[li] = Tensor<T>(Shape{B, TT, G4});
            Cs[li] = Tensor<T>(Shape{B, TT, H});
            Ys[li] = yl;
            f.gates = Gs[li].data();
            f.c = Cs[li].data();
        } else {
            f.gates = gates_ws.data();
        }
        f.y = yl.data();
        f.h_last = hn.data() + l * B * H;
        f.c_last = cn.data() + l * B * H;
        f.run();
        if (l < L - 1) {
            if (drop) {
                // Inverted dropout on the input of the next layer; the same mask at any thread count.
                Tensor<T> m = Tensor<T>::uninitialized(Shape{B, TT, H});  // every element drawn
                sparsepose::detail::draw_dropout_mask(*rng, m.numel(), dropout, m.data());
                Tensor<T> dropped(Shape{B, TT, H});
                dropped.array() = yl.array() * m.array();
                masks[li] = m;
                input_holder = dropped;
            } else {
                input_holder = yl;
            }
            input = input_holder.data();
        }
    }

    auto ynode = std::make_shared<Node<T>>();
    auto hnode = std::make_shared<Node<T>>();
    auto cnode = std::make_shared<Node<T>>();
    ynode->value = y;
    hnode->value = hn;
    cnode->value = cn;
    ynode->op = hnode->op = cnode->op = "lstm";
    if (record) {
        Tape<T>& tape = Tape<T>::active();
        std::weak_ptr<Node<T>> hw = hnode, cw = cnode;
        ynode->requires_grad = hnode->requires_grad = cnode->requires_grad = true;
        tape.push(ynode, [x, h0, c0, layers, X, Gs, Cs, Ys, masks, hw, cw, B, TT, I0, H, L](const Tensor<T>& gy) {
            auto hnode_s = hw.lock();
            auto cnode_s = cw.lock();
            const T* ghn = hnode_s && hnode_s->grad.defined() ? hnode_s->grad.data() : nullptr;
            const T* gcn = cnode_s && cnode_s->grad.defined() ? cnode_s->grad.data() : nullptr;
            T* gh0 = h0.requires_grad() ? h0.node()->grad_buffer().data() : nullptr;
            T* gc0 = c0.requires_grad() ? c0.node()->grad_buffer().data() : nullptr;
            Tensor<T> dy = gy;  // gradient of the current layer's outputs
            for (int64_t l = L - 1; l >= 0; --l) {
                const size_t li = static_cast<size_t>(l);
                const LstmWeights<T>& w = layers[li];
                const int64_t I = l == 0 ? I0 : H;
                Tensor<T> dG(Shape{B, TT, 4 * H});
                Tensor<T> dx;
                const bool want_dx = l > 0 || x.requires_grad();
                if (want_dx) dx = Tensor<T>(Shape{B, TT, I});
                detail::LstmLayerBackward<T> bk;
                bk.B = B;
                bk.T_ = TT;
                bk.I = I;
                bk.H = H;
                bk.x = X[li].data();
                bk.w_ih = w.w_ih.value().data();
                bk.w_hh = w.w_hh.value().data();
                bk.h0 = h0.defined() ? h0.value().data() + l * B * H : nullptr;
                bk.c0 = c0.defined() ? c0.value().data() + l * B * H : nullptr;
                bk.gates = Gs[li].data();
                bk.c = Cs[li].data();
                bk.y = Ys[li].data();
                bk.dy = dy.defined() ? dy.data() : nullptr;
                bk.dh_n = ghn ? ghn + l * B * H : nullptr;
                bk.dc_n = gcn ? gcn + l * B * H : nullptr;
                bk.dG = dG.data();
                bk.dh0 = gh0 ? gh0 + l * B * H : nullptr;
                bk.dc0 = gc0 ? gc0 + l * B * H : nullptr;
                bk.dx = want_dx ? dx.data() : nullptr;
                bk.gw_ih = w.w_ih.requires_grad() ? w.w_ih.node()->grad_buffer().data() : nullptr;
                bk.gw_hh = w.w_hh.requires_grad() ? w.w_hh.node()->grad_buffer().data() : nullptr;
                bk.gb_ih = w.b_ih.defined() && w.b_ih.requires_grad() ? w.b_ih.node()->grad_buffer().data() : nullptr;
                bk.gb_hh = w.b_hh.defined() && w.b_hh.requires_grad() ? w.b_hh.node()->grad_buffer().data() : nullptr;
                bk.run();
                if (l > 0) {
                    if (masks[li - 1].defined()) dx.array() *= masks[li - 1].array();
                    dy = dx;
                } else if (x.requires_grad()) {
                    x.accumulate_grad(dx);
                }
            }
        });
        // h_n and c_n: a gradient reaching them alone must still trigger the backward above.
        std::weak_ptr<Node<T>> yw = ynode;
        auto trigger = [yw](const Tensor<T>&) {
            if (auto yn = yw.lock()) yn->grad_buffer();
        };
        tape.push(hnode, trigger);
        tape.push(cnode, trigger);
    }
    return LstmResult<T>{Var<T>(ynode), Var<T>(hnode), Var<T>(cnode)};
}

// The plain reference (test oracle): the same stack written as loops with std::exp / std::tanh, no dropout.
// Returns y [B, T, H], h_n and c_n [L, B, H] in `out`.
template <class T>
void lstm_ref(const Tensor<T>& x, const Tensor<T>& h0, const Tensor<T>& c0,
              const std::vector<std::vector<Tensor<T>>>& weights /* per layer: w_ih, w_hh, b_ih, b_hh */,
              Tensor<T>& y, Tensor<T>& h_n, Tensor<T>& c_n) {
    const int64_t B = x.dim(0), TT = x.dim(1);
    const int64_t L = static_cast<int64_t>(weights.size());
    const int64_t H = weights[0][1].dim(1);
    auto sigmoid = [](T v) { return T(1) / (T(1) + std::exp(-v)); };
    Tensor<T> in = x.clone();
    h_n = Tensor<T>(Shape{L, B, H});
    c_n = Tensor<T>(Shape{L, B, H});
    for (int64_t l = 0; l < L; ++l) {
        const auto& w = weights[static_cast<size_t>(l)];
        const int64_t I = in.dim(2);
        Tensor<T> out(Shape{B, TT, H});
        for (int64_t b = 0; b < B; ++b) {
            std::vector<T> h(static_cast<size_t>(H)), c(static_cast<size_t>(H)), z(static_cast<size_t>(4 * H));
            for (int64_t j = 0; j < H; ++j) {
                h[static_cast<size_t>(j)] = h0.defined() ? h0.at({l, b, j}) : T(0);
                c[static_cast<size_t>(j)] = c0.defined() ? c0.at({l, b, j}) : T(0);
            }
            for (int64_t t = 0; t < TT; ++t) {
                for (int64_t r = 0; r < 4 * H; ++r) {
                    T acc = w.size() > 2 ? w[2][r] + w[3][r] : T(0);
                    for (int64_t k = 0; k < I; ++k) acc += w[0].at({r, k}) * in.at({b, t, k});
                    for (int64_t k = 0; k < H; ++k) acc += w[1].at({r, k}) * h[static_cast<size_t>(k)];
                    z[static_cast<size_t>(r)] = acc;
                }
                for (int64_t j = 0; j < H; ++j) {
                    const size_t u = static_cast<size_t>(j);
                    T ig = sigmoid(z[u]), fg = sigmoid(z[u + H]), gg = std::tanh(z[u + 2 * H]), og = sigmoid(z[u + 3 * H]);
                    c[u] = fg * c[u] + ig * gg;
                    h[u] = og * std::tanh(c[u]);
                    out.at({b, t, j}) = h[u];
                }
            }
            for (int64_t j = 0; j < H; ++j) {
                h_n.at({l, b, j}) = h[static_cast<size_t>(j)];
                c_n.at({l, b, j}) = c[static_cast<size_t>(j)];
            }
        }
        in = out;
    }
    y = in;
}

}  // namespace sparsepose::nn
