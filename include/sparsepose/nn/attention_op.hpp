#pragma once
// Scaled dot-product attention over packed heads: ONE fused op (scale, masks, softmax, dropout of the
// weights, weighted sum) with a hand-written backward. The multi-head module (multihead_attention.hpp)
// puts the in/out projections around it.
//
// Shapes (batch first; heads packed along the features, as PyTorch's nn.MultiheadAttention):
//   q: [B, Tq, E]   k: [B, Tk, E]   v: [B, Tk, E]   ->  out: [B, Tq, E]      E = heads * d
//   head h reads and writes feature columns [h*d, (h+1)*d) of q, k, v and out (no transposes are made).
//   Packed variants: attention_qkv(qkv [B, T, 3E]) for self attention (q | k | v in PyTorch's in_proj
//   order) and attention_q_kv(q [B, Tq, E], kv [B, Tk, 2E]) for cross attention (k | v).
//   mask.key_padding: [B, Tk], nonzero = ignore this key (PyTorch key_padding_mask == True)
//   mask.attn:        [Tq, Tk], boolean (nonzero = this query may not see this key) or, with
//                     mask.additive, a float mask added to the scores (-inf allowed, NaN / +inf rejected)
//   mask.causal:      also forbid key j > query i
//
// Per (b, h):   S = Q_h K_h^T / sqrt(d) + mask          (scores)
//               P = softmax over each row of S           (masked scores get exactly 0)
//               P' = P * keep / (1 - p)                  (dropout of the weights, training only)
//               O_h = P' V_h
// Backward:     dV_h += P'^T dO_h;   dP' = dO_h V_h^T;   dP = dP' * keep / (1 - p)
//               dS = P * (dP - rowsum(dP * P))           (softmax backward)
//               dQ_h += dS K_h / sqrt(d);   dK_h += dS^T Q_h / sqrt(d)
// Saved for backward: P [B, H, Tq, Tk] (and the keep mask when dropout is active).
//
// Note [fully masked rows]: a query whose every key is masked attends to nothing. PyTorch 1.13 returns NaN
// there; we define its weights as all zero, so its output row is 0 (after out_proj: the bias) and no
// gradient flows through it. This is the limit of giving the masked keys a score that goes to -inf, and it
// keeps one padded sequence from poisoning a whole batch with NaN. fully_masked_rows() counts such rows.
//
// Threads: one OpenMP loop over the B * H (batch, head) pairs when the work is large enough; each pair is
// computed by one thread from start to end, so the result does not depend on the thread count.
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <vector>

#include "../core/gemm.hpp"
#include "../core/kernels/softmax.hpp"
#include "../core/parallel.hpp"
#include "../core/ops/dropout.hpp"
#include "../core/rng.hpp"
#include "../core/tape.hpp"

namespace sparsepose::nn {

template <class T>
struct AttentionMask {
    Tensor<T> key_padding;  // [B, Tk] or undefined
    Tensor<T> attn;         // [Tq, Tk] or undefined
    bool additive = false;  // attn is added to the scores instead of being a boolean mask
    bool causal = false;    // forbid key j > query i

    bool empty() const { return !key_padding.defined() && !attn.defined() && !causal; }
};

// Dropout of the attention weights (PyTorch's MultiheadAttention `dropout`): active when p > 0 and rng set.
struct AttentionDropout {
    double p = 0.0;
    Rng* rng = nullptr;
    bool active() const { return p > 0.0 && rng != nullptr; }

    // Draws the keep multipliers of n attention weights in [B, heads, Tq, Tk] order into keep[0, n), by
    // the dropout rule (detail::draw_dropout_mask: 0 when the element's uniform() draw is < p, else
    // 1 / (1 - p)). The attention op and MultiheadAttention's one-token shortcut both draw through this, so
    // they drop the same weights.
    template <class T>
    void draw_keep(int64_t n, T* keep) const {
        sparsepose::detail::draw_dropout_mask(*rng, n, p, keep);
    }
};

namespace detail {

// One attention problem: operands as (pointer to head 0's first column, row stride in elements).
template <class T>
struct AttentionProblem {
    int64_t B = 0, Tq = 0, Tk = 0, E = 0, H = 0, d = 0;
    const T* q = nullptr;
    int64_t ldq = 0;
    const T* k = nullptr;
    int64_t ldk = 0;
    const T* v = nullptr;
    int64_t ldv = 0;
    T scale = 1;
    const T* key_padding = nullptr;  // [B, Tk]
    const T* attn = nullptr;         // [Tq, Tk]
    bool additive = false;
    bool causal = false;
};

// Scores of query row i of batch b (already scaled, in s[0..Tk)) -> softmax weights in place, with the masks.
// Returns false (and writes zeros) when every key is masked. The masks set scores to -inf; the softmax is
// kernels::softmax_row (core/kernels/softmax.hpp), the same kernel as the runtime's attention.
template <class T>
bool masked_softmax_row(const AttentionProblem<T>& pr, int64_t b, int64_t i, T* s) {
    const T neg_inf = -std::numeric_limits<T>::infinity();
    const T* kp = pr.key_padding ? pr.key_padding + b * pr.Tk : nullptr;
    const T* am = pr.attn ? pr.attn + i * pr.Tk : nullptr;
    for (int64_t j = 0; j < pr.Tk; ++j) {
        bool masked = (kp && kp[j] != T(0)) || (pr.causal && j > i);
        if (am) {
            if (pr.additive)
                s[j] += am[j];
            else if (am[j] != T(0))
                masked = true;
        }
        if (masked) s[j] = neg_inf;
    }
    return kernels::softmax_row(pr.Tk, s);
}

// Forward of one (b, h) pair: P (Tq x Tk, written), O (out + b*Tq*E + h*d, row stride E).
// keep: the dropout multipliers of this pair (or null); scratch: Tq * Tk values when keep is set.
template <class T>
int64_t attention_pair_forward(const AttentionProblem<T>& pr, int64_t b, int64_t h, T* P, const T* keep, T* scratch,
                               T* out) {
    const int64_t Tq = pr.Tq, Tk = pr.Tk, d = pr.d;
    const T* qh = pr.q + b * Tq * pr.ldq + h * d;
    const T* kh = pr.k + b * Tk * pr.ldk + h * d;
    const T* vh = pr.v + b * Tk * pr.ldv + h * d;
    // S = scale * Q_h K_h^T   [Tq, Tk]
    gemm<T>(false, true, Tq, Tk, d, pr.scale, qh, pr.ldq, kh, pr.ldk, T(0), P, Tk);
    int64_t fully_masked = 0;
    for (int64_t i = 0; i < Tq; ++i)
        if (!masked_softmax_row(pr, b, i, P + i * Tk)) ++fully_masked;
    const T* weights = P;
    if (keep) {
        for (int64_t x = 0; x < Tq * Tk; ++x) scratch[x] = P[x] * keep[x];
        weights = scratch;
    }
    // O_h = P' V_h   [Tq, d]
    gemm<T>(false, false, Tq, d, Tk, T(1), weights, Tk, vh, pr.ldv, T(0), out + b * Tq * pr.E + h * d, pr.E);
    return fully_masked;
}

// Backward of one (b, h) pair. g: dOut [B, Tq, E]. gq/gk/gv: gradient buffers laid out like q/k/v (same
// strides), offset to head 0's first column; null when not needed. scratch: 2 * Tq * Tk values.
template <class T>
// bq, bk, bv: 1 adds into the gradient blocks, 0 overwrites them (a fresh buffer the pairs write whole).
void attention_pair_backward(const AttentionProblem<T>& pr, int64_t b, int64_t h, const T* P, const T* keep,
                             const T* g, T* gq, T* gk, T* gv, T bq, T bk, T bv, T* scratch) {
    const int64_t Tq = pr.Tq, Tk = pr.Tk, d = pr.d;
    const T* qh = pr.q + b * Tq * pr.ldq + h * d;
    const T* kh = pr.k + b * Tk * pr.ldk + h * d;
    const T* vh = pr.v + b * Tk * pr.ldv + h * d;
    const T* gh = g + b * Tq * pr.E + h * d;
    T* dP = scratch;
    T* Pd = scratch + Tq * Tk;
    const T* weights = P;
    if (keep) {
        for (int64_t x = 0; x < Tq * Tk; ++x) Pd[x] = P[x] * keep[x];
        weights = Pd;
    }
    // dV_h += P'^T dO_h   [Tk, d]
    if (gv) gemm<T>(true, false, Tk, d, Tq, T(1), weights, Tk, gh, pr.E, bv, gv + b * Tk * pr.ldv + h * d, pr.ldv);
    if (!gq && !gk) return;
    // dP' = dO_h V_h^T   [Tq, Tk]
    gemm<T>(false, true, Tq, Tk, d, T(1), gh, pr.E, vh, pr.ldv, T(0), dP, Tk);
    // dS = P * (dP - rowsum(dP * P)), with dP = dP' * keep
    for (int64_t i = 0; i < Tq; ++i) {
        T* dp = dP + i * Tk;
        const T* p = P + i * Tk;
        if (keep) {
            const T* kr = keep + i * Tk;
            for (int64_t j = 0; j < Tk; ++j) dp[j] *= kr[j];
        }
        T dot = 0;
        for (int64_t j = 0; j < Tk; ++j) dot += dp[j] * p[j];
        for (int64_t j = 0; j < Tk; ++j) dp[j] = p[j] * (dp[j] - dot);
    }
    // dQ_h += scale dS K_h   [Tq, d];   dK_h += scale dS^T Q_h   [Tk, d]
    if (gq) gemm<T>(false, false, Tq, d, Tk, pr.scale, dP, Tk, kh, pr.ldk, bq, gq + b * Tq * pr.ldq + h * d, pr.ldq);
    if (gk) gemm<T>(true, false, Tk, d, Tq, pr.scale, dP, Tk, qh, pr.ldq, bk, gk + b * Tk * pr.ldk + h * d, pr.ldk);
}

// Runs f(pair) over the B * H pairs, on the threads when the work is worth it.
template <class F>
void for_each_attention_pair(int64_t pairs, int64_t work_per_pair, F&& f) {
    const int threads = num_threads();
    const bool par = pairs > 1 && threads > 1 && !in_parallel_region() && pairs * work_per_pair >= 32768;
    (void)par;
    (void)threads;
#ifdef _OPENMP
    // num_threads() explicitly: a thread OpenMP did not start (the demo's run threads) has the default team size
#pragma omp parallel for num_threads(threads) schedule(static) if (par)
#endif
    for (int64_t bh = 0; bh < pairs; ++bh) f(bh);
}

inline int64_t& fully_masked_counter() {
    static thread_local int64_t n = 0;
    return n;
}

template <class T>
void validate_attention_mask(const char* op, const AttentionMask<T>& mask, int64_t B, int64_t Tq, int64_t Tk) {
    if (mask.key_padding.defined() && mask.key_padding.shape() != Shape{B, Tk})
        fail(op, ": key_padding mask must be [B, T_key] = [", B, ", ", Tk, "], got ", mask.key_padding.shape().str());
    if (mask.attn.defined()) {
        if (mask.attn.shape() != Shape{Tq, Tk})
            fail(op, ": attention mask must be [T_query, T_key] = [", Tq, ", ", Tk, "], got ", mask.attn.shape().str());
        for (int64_t x = 0; x < mask.attn.numel(); ++x) {
            const T a = mask.attn[x];
            if (std::isnan(a) || (mask.additive && a == std::numeric_limits<T>::infinity()))
                fail(op, ": attention mask value ", a, " at [", x / Tk, ", ", x % Tk,
                     "] (an additive mask may hold finite values and -inf only)");
        }
    }
    if (mask.key_padding.defined())
        for (int64_t x = 0; x < mask.key_padding.numel(); ++x)
            if (std::isnan(mask.key_padding[x]))
                fail(op, ": key_padding mask value NaN at [", x / Tk, ", ", x % Tk, "]");
}

// The shared implementation. q/k/v: the Vars holding the operands (may be the same Var for packed
// inputs), each with the column offset of its head-0 block and its row stride.
template <class T>
Var<T> attention_impl(const char* op, const Var<T>& qv, int64_t q_col, const Var<T>& kv, int64_t k_col,
                      const Var<T>& vv, int64_t v_col, int64_t B, int64_t Tq, int64_t Tk, int64_t E, int64_t heads,
                      const AttentionMask<T>& mask, const AttentionDropout& drop) {
    if (heads <= 0 || E % heads != 0)
        fail(op, ": embed dim ", E, " is not divisible by the number of heads ", heads);
    validate_attention_mask(op, mask, B, Tq, Tk);
    if (drop.p < 0.0 || drop.p >= 1.0) fail(op, ": dropout probability ", drop.p, " is outside [0, 1)");
    AttentionProblem<T> pr;
    pr.B = B;
    pr.Tq = Tq;
    pr.Tk = Tk;
    pr.E = E;
    pr.H = heads;
    pr.d = E / heads;
    pr.ldq = qv.dim(-1);
    pr.ldk = kv.dim(-1);
    pr.ldv = vv.dim(-1);
    pr.q = qv.value().data() + q_col;
    pr.k = kv.value().data() + k_col;
    pr.v = vv.value().data() + v_col;
    pr.scale = T(1) / std::sqrt(T(pr.d));
    pr.key_padding = mask.key_padding.defined() ? mask.key_padding.data() : nullptr;
    pr.attn = mask.attn.defined() ? mask.attn.data() : nullptr;
    pr.additive = mask.additive;
    pr.causal = mask.causal;

    const int64_t pairs = B * heads, pp = Tq * Tk;
    Tensor<T> out(Shape{B, Tq, E});
    Tensor<T> P(Shape{B, heads, Tq, Tk});
    Tensor<T> keep;
    if (drop.active()) {
        keep = Tensor<T>::uninitialized(P.shape());  // every element drawn
        drop.draw_keep(keep.numel(), keep.data());
    }
    if (pairs > 0 && pp > 0) {
        std::vector<int64_t> masked_rows(static_cast<size_t>(pairs), 0);
        const bool need_scratch = keep.defined();
        for_each_attention_pair(pairs, pp * pr.d, [&](int64_t bh) {
            std::vector<T> scratch(need_scratch ? static_cast<size_t>(pp) : 0);
            masked_rows[static_cast<size_t>(bh)] = attention_pair_forward(
                pr, bh / heads, bh % heads, P.data() + bh * pp, keep.defined() ? keep.data() + bh * pp : nullptr,
                scratch.data(), out.data());
        });
        int64_t total = 0;
        for (int64_t n : masked_rows) total += n;
        fully_masked_counter() += total / heads;
    }

    const bool record = needs_grad(qv, kv, vv);
    if (!record) return make_result(op, std::move(out), false, [](const Tensor<T>&) {});
    return make_result(op, std::move(out), true,
                       [qv, kv, vv, q_col, k_col, v_col, pr, P, keep, pairs, pp](const Tensor<T>& g) {
                           AttentionProblem<T> p = pr;
                           // Gradient buffers, resolved before the threads start (they may allocate). The
                           // pairs write every element of an operand's [B, T, E] block once, so a node's
                           // fresh buffer whose operands' blocks are distinct and cover it (qkv: q | k | v;
                           // q_kv: q, and k | v; three separate nodes) is overwritten (beta 0), not
                           // zero-filled first; a shared block (attention(x, x, x)) or an old buffer is
                           // added to.
                           struct Operand {
                               const Var<T>* var;
                               int64_t col;
                               T* grad = nullptr;
                               T beta = T(1);
                           };
                           Operand ops[3] = {{&qv, q_col}, {&kv, k_col}, {&vv, v_col}};
                           for (Operand& a : ops) {
                               if (!a.var->requires_grad() || a.grad != nullptr) continue;
                               Node<T>* node = a.var->node();
                               // The column offsets of the operands on this node, sorted: distinct when no
                               // two are equal.
                               std::array<int64_t, 3> cols{};
                               int64_t count = 0;
                               for (const Operand& b : ops)
                                   if (b.var->node() == node) cols[static_cast<size_t>(count++)] = b.col;
                               std::sort(cols.begin(), cols.begin() + count);
                               const bool distinct =
                                   std::adjacent_find(cols.begin(), cols.begin() + count) == cols.begin() + count;
                               const bool whole = pairs > 0 && pp > 0 && distinct && count * p.E == a.var->dim(-1);
                               bool fresh = false;
                               T* buf = whole ? node->grad_buffer_to_write(fresh).data() : node->grad_buffer().data();
                               for (Operand& b : ops)
                                   if (b.var->node() == node) {
                                       b.grad = buf + b.col;
                                       b.beta = fresh ? T(0) : T(1);
                                   }
                           }
                           T* gq = qv.requires_grad() ? ops[0].grad : nullptr;
                           T* gk = kv.requires_grad() ? ops[1].grad : nullptr;
                           T* gv = vv.requires_grad() ? ops[2].grad : nullptr;
                           if (pairs == 0 || pp == 0) return;
                           for_each_attention_pair(pairs, pp * p.d, [&](int64_t bh) {
                               std::vector<T> scratch(static_cast<size_t>(2 * pp));
                               attention_pair_backward(p, bh / p.H, bh % p.H, P.data() + bh * pp,
                                                       keep.defined() ? keep.data() + bh * pp : nullptr, g.data(),
                                                       gq, gk, gv, ops[0].beta, ops[1].beta, ops[2].beta,
                                                       scratch.data());
                           });
                       });
}

}  // namespace detail

// Number of fully masked query rows met by attention ops on this thread (see Note [fully masked rows]).
inline int64_t fully_masked_rows() { return detail::fully_masked_counter(); }
inline void reset_fully_masked_rows() { detail::fully_masked_counter() = 0; }

// op: attention
// q: [B, Tq, E]  k: [B, Tk, E]  v: [B, Tk, E]  ->  [B, Tq, E]
template <class T>
Var<T> attention(const Var<T>& q, const Var<T>& k, const Var<T>& v, int64_t heads,
                 const AttentionMask<T>& mask = AttentionMask<T>(), const AttentionDropout& drop = AttentionDropout()) {
    if (q.rank() != 3 || k.rank() != 3 || v.rank() != 3 || k.shape() != v.shape() || q.dim(0) != k.dim(0) ||
        q.dim(2) != k.dim(2))
        fail("attention: needs q [B, Tq, E], k and v [B, Tk, E]; got q ", q.shape().str(), ", k ", k.shape().str(),
             ", v ", v.shape().str());
    return detail::attention_impl("attention", q, 0, k, 0, v, 0, q.dim(0), q.dim(1), k.dim(1), q.dim(2), heads, mask,
                                  drop);
}

// op: attention_qkv
// qkv: [B, T, 3E] (q | k | v along the features)  ->  [B, T, E]      (self attention)
template <class T>
Var<T> attention_qkv(const Var<T>& qkv, int64_t heads, const AttentionMask<T>& mask = AttentionMask<T>(),
                     const AttentionDropout& drop = AttentionDropout()) {
    if (qkv.rank() != 3 || qkv.dim(2) % 3 != 0)
        fail("attention_qkv: needs qkv [B, T, 3E], got ", qkv.shape().str());
    const int64_t E = qkv.dim(2) / 3;
    return detail::attention_impl("attention_qkv", qkv, 0, qkv, E, qkv, 2 * E, qkv.dim(0), qkv.dim(1), qkv.dim(1), E,
                                  heads, mask, drop);
}

// op: attention_q_kv
// q: [B, Tq, E]  kv: [B, Tk, 2E] (k | v along the features)  ->  [B, Tq, E]      (cross attention)
template <class T>
Var<T> attention_q_kv(const Var<T>& q, const Var<T>& kv, int64_t heads, const AttentionMask<T>& mask = AttentionMask<T>(),
                      const AttentionDropout& drop = AttentionDropout()) {
    if (q.rank() != 3 || kv.rank() != 3 || q.dim(0) != kv.dim(0) || kv.dim(2) != 2 * q.dim(2))
        fail("attention_q_kv: needs q [B, Tq, E] and kv [B, Tk, 2E]; got q ", q.shape().str(), ", kv ",
             kv.shape().str());
    const int64_t E = q.dim(2);
    return detail::attention_impl("attention_q_kv", q, 0, kv, 0, kv, E, q.dim(0), q.dim(1), kv.dim(1), E, heads, mask,
                                  drop);
}

// The plain reference (test oracle): the same function written as loops over b, h, i, j, c, no dropout.
// q: [B, Tq, E]  k, v: [B, Tk, E]  ->  [B, Tq, E]
template <class T>
Tensor<T> attention_ref(const Tensor<T>& q, const Tensor<T>& k, const Tensor<T>& v, int64_t heads,
                        const AttentionMask<T>& mask = AttentionMask<T>()) {
    const int64_t B = q.dim(0), Tq = q.dim(1), Tk = k.dim(1), E = q.dim(2), d = E / heads;
    const T neg_inf = -std::numeric_limits<T>::infinity();
    Tensor<T> out(Shape{B, Tq, E});
    std::vector<T> s(static_cast<size_t>(Tk));
    for (int64_t b = 0; b < B; ++b)
        for (int64_t h = 0; h < heads; ++h)
            for (int64_t i = 0; i < Tq; ++i) {
                T m = neg_inf;
                for (int64_t j = 0; j < Tk; ++j) {
                    T dot = 0;
                    for (int64_t c = 0; c < d; ++c) dot += q.at({b, i, h * d + c}) * k.at({b, j, h * d + c});
                    T sc = dot / std::sqrt(T(d));
                    bool masked = mask.causal && j > i;
                    if (mask.key_padding.defined() && mask.key_padding.at({b, j}) != T(0)) masked = true;
                    if (mask.attn.defined()) {
                        if (mask.additive)
                            sc += mask.attn.at({i, j});
                        else if (mask.attn.at({i, j}) != T(0))
                            masked = true;
                    }
                    s[static_cast<size_t>(j)] = masked ? neg_inf : sc;
                    m = std::max(m, s[static_cast<size_t>(j)]);
                }
                if (m == neg_inf) continue;  // fully masked: output row stays 0
                T sum = 0;
                for (auto& x : s) {
                    x = x == neg_inf ? T(0) : std::exp(x - m);
                    sum += x;
                }
                for (int64_t c = 0; c < d; ++c) {
                    T acc = 0;
                    for (int64_t j = 0; j < Tk; ++j) acc += s[static_cast<size_t>(j)] / sum * v.at({b, j, h * d + c});
                    out.at({b, i, h * d + c}) = acc;
                }
            }
    return out;
}

}  // namespace sparsepose::nn
