#pragma once
// StreamingPipeline: per-frame causal inference of a tracker model (runtime/model_bundle.hpp), the
// interface the Tracker uses. step(X_t) reproduces eval::SequenceModelPredictor::predict_6d frame by frame
// (window padding by repeating frame 0 at a cold start, Eq. 4-7 per frame, zero LSTM state per window),
// within float rounding; ReferencePipeline (reference_pipeline.hpp) is the plain path it is tested against.
//
// Shapes (D = d_model, W = encoder window, L = W + 1 tokens, nh heads of dh = D / nh, Ff = feed-forward,
// E = embedding_dim, S = sequence window, H = LSTM hidden, G = 4H, I0 = 54 + E (54 without the embedding)):
//   per frame, computed ONCE and kept in rings (they do not depend on the window position):
//     h_in[t]  = W_in X_t + b_in                         [D]       ring of W    (the PE is added after it)
//     M*_t     = sparse encoder over the window ending at t  [D]
//     E_t      = W_e M*_t + b_e                          [E]       (Eq. in Fig. 2)
//     gx0[t]   = W_ih0 [n(X_t) | E_t]                    [G]       ring of S    (n = Eq. 4-7, per frame only)
//   per frame, over the window:
//     tokens   = [latent_token ; h_in[t-W+1 .. t]] + PE[0 .. W]     [L, D]
//     layers 0 .. nl-2 in full (post-norm): qkv [L, 3D] = tokens W_qkv^T + b; per head P = softmax(Q K^T / sqrt(dh))
//       [L, L], O = P V; out_proj; norm1; FF [L, Ff]; norm2
//     last layer: only the latent token's row: k, v [L, 2D] of all tokens, q [D] of token 0, attention of one
//       query, out_proj, norm1, FF and norm2 of one row -> M*_t
//     LSTM layer 0: S steps from zero state over gx0 of frames t-S+1 .. t (+ b_ih + b_hh + W_hh h_{k-1});
//     layers l > 0: G_l [S, G] = Y_{l-1} W_ih_l^T, then the recurrence; only the last step's h reaches the head:
//     out [132] = W_head h_{S-1} + b_head (raw 6D)
// Everything runs on buffers allocated in the constructor, as plain loops + core/gemm.hpp calls (no tape,
// no Var, no Tensor allocation in step()). Threads: gemm's own panels, the attention heads and the
// element-wise row passes split across OpenMP threads; every value is computed by the same serial code
// whatever the thread count, so results do not depend on it beyond gemm's documented behaviour.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "../core/error.hpp"
#include "../core/gemm.hpp"
#include "../core/parallel.hpp"
#include "../core/tensor.hpp"
#include "../data/sparse_signals.hpp"
#include "../nn/lstm_op.hpp"
#include "../nn/positional_encoding.hpp"
#include "model_bundle.hpp"

namespace sparsepose::runtime {

namespace detail {

// Below this much work (about a multiply-add or a cheap element op each) a pass stays on one thread: a
// fork/join costs 1-2 us with warm threads, and on a busy machine a second thread may not run at once.
inline constexpr double kParallelMinWork = double(1 << 17);

// Row passes over n rows: split across threads above kParallelMinWork (each row by one thread, same code).
template <class Fn>
void for_rows(int64_t n, int64_t work_per_row, Fn&& fn) {
#ifdef _OPENMP
    const int nt = num_threads();
    if (nt > 1 && !in_parallel_region() && n > 1 && double(n) * double(work_per_row) >= kParallelMinWork) {
#pragma omp parallel for schedule(static) num_threads(nt)
        for (int64_t r = 0; r < n; ++r) fn(r);
        return;
    }
#endif
    (void)work_per_row;
    for (int64_t r = 0; r < n; ++r) fn(r);
}

// In place: x = LayerNorm(x) * w + b over C values (PyTorch's biased variance, eps inside the root).
inline void layer_norm_row(float* x, int64_t C, const float* w, const float* b, float eps) {
    const float invC = 1.0f / static_cast<float>(C);
    float m = 0;
    for (int64_t j = 0; j < C; ++j) m += x[j];
    m *= invC;
    float v = 0;
    for (int64_t j = 0; j < C; ++j) v += (x[j] - m) * (x[j] - m);
    v *= invC;
    const float s = 1.0f / std::sqrt(v + eps);
    for (int64_t j = 0; j < C; ++j) x[j] = (x[j] - m) * s * w[j] + b[j];
}

// In place: x = act(x + bias).
inline void bias_activation_row(float* x, const float* bias, int64_t n, nn::Activation a) {
    constexpr float kSqrt1_2 = 0.70710678118654752440f, kSqrt2OverPi = 0.79788456080286535588f, kCoef = 0.044715f;
    switch (a) {
        case nn::Activation::relu:
            for (int64_t j = 0; j < n; ++j) x[j] = std::max(x[j] + bias[j], 0.0f);
            break;
        case nn::Activation::gelu:
            for (int64_t j = 0; j < n; ++j) {
                const float v = x[j] + bias[j];
                x[j] = 0.5f * v * (1.0f + std::erf(v * kSqrt1_2));
            }
            break;
        case nn::Activation::gelu_tanh:
            for (int64_t j = 0; j < n; ++j) {
                const float v = x[j] + bias[j];
                x[j] = 0.5f * v * (1.0f + std::tanh(kSqrt2OverPi * (v + kCoef * v * v * v)));
            }
            break;
    }
}

inline void add_row(float* x, const float* b, int64_t n) {
    for (int64_t j = 0; j < n; ++j) x[j] += b[j];
}

// In place softmax of n scores (max subtracted first, as the attention op).
inline void softmax_row(float* s, int64_t n) {
    float m = -std::numeric_limits<float>::infinity();
    for (int64_t j = 0; j < n; ++j) m = std::max(m, s[j]);
    float sum = 0;
    for (int64_t j = 0; j < n; ++j) {
        s[j] = std::exp(s[j] - m);
        sum += s[j];
    }
    const float inv = 1.0f / sum;
    for (int64_t j = 0; j < n; ++j) s[j] *= inv;
}

using Vec = Eigen::Matrix<float, Eigen::Dynamic, 1>;
using StridedRows = Eigen::Map<const RowMatrix<float>, Eigen::Unaligned, Eigen::OuterStride<>>;

// y [n] = W [n, k] x [k], row-major W (contiguous), with Eigen's GEMV directly: gemm's one-row path (an
// Eigen product of strided maps) heap-allocates a temporary per call, this form does not (checked by
// tests/test_runtime_no_alloc.cpp).
inline void gemv(const float* W, const float* x, float* y, int64_t n, int64_t k) {
    Eigen::Map<Vec>(y, n).noalias() = ConstMatrixMap<float>(W, n, k) * Eigen::Map<const Vec>(x, k);
}

}  // namespace detail

class StreamingPipeline {
public:
    explicit StreamingPipeline(const ModelBundle& bundle) : bundle_(bundle) {
        if (!bundle_.seq) fail("StreamingPipeline: the model bundle has no sequence model");
        const model::SequenceModel<float>& seq = *bundle_.seq;
        emb_ = seq.uses_motion_embedding();
        if (emb_ && !bundle_.sparse) fail("StreamingPipeline: the sequence model uses motion embeddings but the bundle has no sparse encoder");
        S_ = bundle_.sequence_window();
        if (S_ < 1) fail("StreamingPipeline: sequence window must be >= 1, got ", S_);
        const model::SequenceConfig& sc = seq.config();
        H_ = sc.hidden;
        G_ = 4 * H_;
        nls_ = sc.layers;
        E_ = emb_ ? seq.embedding_dim() : 0;
        I0_ = F + E_;
        const nn::ParameterStore<float>& ss = seq.store();
        auto p = [](const nn::ParameterStore<float>& st, const std::string& name) { return st.get(name).value.data(); };
        if (emb_) {
            emb_w_ = p(ss, "embedding.weight");
            emb_b_ = p(ss, "embedding.bias");
        }
        lstm_.resize(static_cast<size_t>(nls_));
        bias_ = Tensor<float>(Shape{nls_, G_});
        for (int64_t l = 0; l < nls_; ++l) {
            const std::string s = "_l" + std::to_string(l);
            lstm_[static_cast<size_t>(l)].w_ih = p(ss, "lstm.weight_ih" + s);
            lstm_[static_cast<size_t>(l)].w_hh = p(ss, "lstm.weight_hh" + s);
            float* bl = bias_.data() + l * G_;
            const bool has_bias = ss.contains("lstm.bias_ih" + s);
            for (int64_t j = 0; j < G_; ++j)
                bl[j] = has_bias ? p(ss, "lstm.bias_ih" + s)[j] + p(ss, "lstm.bias_hh" + s)[j] : 0.0f;
        }
        head_w_ = p(ss, "head.weight");
        head_b_ = p(ss, "head.bias");

        if (emb_) {
            const model::SparseMotionEncoder<float>& sp = *bundle_.sparse;
            const model::TransformerConfig& tc = sp.config();
            D_ = tc.d_model;
            W_ = sp.window();
            L_ = W_ + 1;
            nh_ = tc.heads;
            dh_ = D_ / nh_;
            Ff_ = tc.feedforward;
            act_ = tc.activation;
            eps_ = static_cast<float>(tc.layer().layer_norm_eps);
            const nn::ParameterStore<float>& es = sp.store();
            in_w_ = p(es, "input.weight");
            in_b_ = p(es, "input.bias");
            token_ = p(es, "latent_token");
            for (int64_t l = 0; l < tc.layers; ++l) {
                const std::string pre = "encoder.layers." + std::to_string(l) + ".";
                EncLayer e;
                e.w_qkv = p(es, pre + "self_attn.in_proj_weight");
                e.b_qkv = p(es, pre + "self_attn.in_proj_bias");
                e.w_o = p(es, pre + "self_attn.out_proj.weight");
                e.b_o = p(es, pre + "self_attn.out_proj.bias");
                e.w_1 = p(es, pre + "linear1.weight");
                e.b_1 = p(es, pre + "linear1.bias");
                e.w_2 = p(es, pre + "linear2.weight");
                e.b_2 = p(es, pre + "linear2.bias");
                e.n1_w = p(es, pre + "norm1.weight");
                e.n1_b = p(es, pre + "norm1.bias");
                e.n2_w = p(es, pre + "norm2.weight");
                e.n2_b = p(es, pre + "norm2.bias");
                enc_.push_back(e);
            }
            pe_ = nn::sinusoidal_table<float>(L_, D_);
            hin_ring_ = Tensor<float>(Shape{W_, D_});
            x_ = Tensor<float>(Shape{L_, D_});
            x1_ = Tensor<float>(Shape{L_, D_});
            qkv_ = Tensor<float>(Shape{L_, 3 * D_});
            scores_ = Tensor<float>(Shape{nh_, L_, L_});
            attn_ = Tensor<float>(Shape{L_, D_});
            ff_ = Tensor<float>(Shape{L_, Ff_});
            q0_ = Tensor<float>(Shape{D_});
            latent_ = Tensor<float>(Shape{D_});
        }
        in0_ = Tensor<float>(Shape{I0_});
        gx0_ring_ = Tensor<float>(Shape{S_, G_});
        gates_ = Tensor<float>(Shape{S_, G_});
        rec_ = Tensor<float>(Shape{G_});
        y_a_ = Tensor<float>(Shape{S_, H_});
        y_b_ = Tensor<float>(Shape{S_, H_});
        c_ = Tensor<float>(Shape{H_});
        out_ = Tensor<float>(Shape{model::kPoseDim});
    }

    // Forget history; the next step() is a cold start.
    void reset() { t_ = 0; }

    // sparse_raw: the 54 raw sparse signals X_t of the newest 30 fps frame (paper layout, internal Y-up
    // frame, as data::sparse_signal_frame gives). Returns the 132 raw 6D values (22 joints x 6, canonical
    // columns layout) for this frame; valid until the next step() / reset(). Allocates nothing.
    const float* step(const float* sparse_raw) {
        if (sparse_raw == nullptr) fail("StreamingPipeline::step: null input (need the 54 sparse signals of a frame)");
        const int64_t t = t_;
        float* in0 = in0_.data();
        std::copy(sparse_raw, sparse_raw + F, in0);
        if (emb_) {
            // h_in[t] = W_in X_t + b_in (raw signals)
            float* h = hin_ring_.data() + (t % W_) * D_;
            detail::gemv(in_w_, sparse_raw, h, D_, F);
            detail::add_row(h, in_b_, D_);
            encode_window(t);  // -> latent_ (M*_t)
            // E_t = W_e M*_t + b_e, into in0[54 ..]
            detail::gemv(emb_w_, latent_.data(), in0 + F, E_, D_);
            detail::add_row(in0 + F, emb_b_, E_);
        }
        data::normalize_global_positions(in0, 1, data::SignalLayout::paper);  // Eq. 4-7 (the first 54 values)
        detail::gemv(lstm_[0].w_ih, in0, gx0_ring_.data() + (t % S_) * G_, G_, I0_);
        run_lstm(t);
        ++t_;
        return out_.data();
    }

    int64_t frames_seen() const { return t_; }
    int64_t sequence_window() const { return S_; }
    int64_t encoder_window() const { return W_; }
    const body::Skeleton& skeleton() const { return bundle_.skeleton; }
    const model::ModelConfig& config() const { return bundle_.seq_config.model; }
    const ModelBundle& bundle() const { return bundle_; }

private:
    static constexpr int64_t F = data::kSparseSignalSize;

    struct EncLayer {
        const float *w_qkv, *b_qkv, *w_o, *b_o, *w_1, *b_1, *w_2, *b_2, *n1_w, *n1_b, *n2_w, *n2_b;
    };
    struct LstmLayer {
        const float* w_ih = nullptr;
        const float* w_hh = nullptr;
    };

    // The sparse encoder over frames t-W+1 .. t (padded by frame 0) -> latent_.
    void encode_window(int64_t t) {
        const int64_t L = L_, D = D_, D3 = 3 * D_;
        float* x = x_.data();
        const float* pe = pe_.data();
        for (int64_t j = 0; j < D; ++j) x[j] = token_[j] + pe[j];
        for (int64_t k = 0; k < W_; ++k) {
            const int64_t f = std::max<int64_t>(t - W_ + 1 + k, 0);
            const float* h = hin_ring_.data() + (f % W_) * D;
            float* xr = x + (k + 1) * D;
            const float* pr = pe + (k + 1) * D;
            for (int64_t j = 0; j < D; ++j) xr[j] = h[j] + pr[j];
        }
        const float scale = 1.0f / std::sqrt(static_cast<float>(dh_));
        const int64_t nl = static_cast<int64_t>(enc_.size());
        for (int64_t l = 0; l + 1 < nl; ++l) {
            const EncLayer& e = enc_[static_cast<size_t>(l)];
            float* qkv = qkv_.data();
            gemm<float>(false, true, L, D3, D, 1.0f, x, D, e.w_qkv, D, 0.0f, qkv, D3);
            detail::for_rows(L, D3, [&](int64_t r) { detail::add_row(qkv + r * D3, e.b_qkv, D3); });
            attention_full(scale);
            // x1 = norm1(x + out_proj(attn))
            float* x1 = x1_.data();
            gemm<float>(false, true, L, D, D, 1.0f, attn_.data(), D, e.w_o, D, 0.0f, x1, D);
            detail::for_rows(L, 4 * D, [&](int64_t r) {
                float* row = x1 + r * D;
                const float* xr = x + r * D;
                for (int64_t j = 0; j < D; ++j) row[j] += e.b_o[j] + xr[j];
                detail::layer_norm_row(row, D, e.n1_w, e.n1_b, eps_);
            });
            // x = norm2(x1 + linear2(act(linear1(x1))))
            float* ff = ff_.data();
            gemm<float>(false, true, L, Ff_, D, 1.0f, x1, D, e.w_1, D, 0.0f, ff, Ff_);
            detail::for_rows(L, 8 * Ff_, [&](int64_t r) { detail::bias_activation_row(ff + r * Ff_, e.b_1, Ff_, act_); });
            gemm<float>(false, true, L, D, Ff_, 1.0f, ff, Ff_, e.w_2, Ff_, 0.0f, x, D);
            detail::for_rows(L, 4 * D, [&](int64_t r) {
                float* row = x + r * D;
                const float* x1r = x1 + r * D;
                for (int64_t j = 0; j < D; ++j) row[j] += e.b_2[j] + x1r[j];
                detail::layer_norm_row(row, D, e.n2_w, e.n2_b, eps_);
            });
        }
        // Last layer: only the latent token's output is used.
        const EncLayer& e = enc_.back();
        float* kv = qkv_.data();  // [L, 2D] (k | v), row stride 2D
        const int64_t D2 = 2 * D;
        gemm<float>(false, true, L, D2, D, 1.0f, x, D, e.w_qkv + D * D, D, 0.0f, kv, D2);
        detail::for_rows(L, D2, [&](int64_t r) { detail::add_row(kv + r * D2, e.b_qkv + D, D2); });
        float* q = q0_.data();
        detail::gemv(e.w_qkv, x, q, D, D);
        detail::add_row(q, e.b_qkv, D);
        float* o = attn_.data();  // row 0: the latent token's attention output [D]
        for (int64_t hd = 0; hd < nh_; ++hd) {
            float* s = scores_.data() + hd * L * L;
            // s [L] = scale * K_h q_h   (K_h: [L, dh] at row stride 2D)
            const detail::StridedRows Kh(kv + hd * dh_, L, dh_, Eigen::OuterStride<>(D2));
            const detail::StridedRows Vh(kv + D + hd * dh_, L, dh_, Eigen::OuterStride<>(D2));
            Eigen::Map<detail::Vec>(s, L).noalias() = scale * (Kh * Eigen::Map<const detail::Vec>(q + hd * dh_, dh_));
            detail::softmax_row(s, L);
            // o_h [dh] = V_h^T s
            Eigen::Map<detail::Vec>(o + hd * dh_, dh_).noalias() = Vh.transpose() * Eigen::Map<const detail::Vec>(s, L);
        }
        float* m = latent_.data();
        float* x1 = x1_.data();  // row 0 as scratch
        detail::gemv(e.w_o, o, x1, D, D);
        for (int64_t j = 0; j < D; ++j) x1[j] += e.b_o[j] + x[j];
        detail::layer_norm_row(x1, D, e.n1_w, e.n1_b, eps_);
        float* ff = ff_.data();
        detail::gemv(e.w_1, x1, ff, Ff_, D);
        detail::bias_activation_row(ff, e.b_1, Ff_, act_);
        detail::gemv(e.w_2, ff, m, D, Ff_);
        for (int64_t j = 0; j < D; ++j) m[j] += e.b_2[j] + x1[j];
        detail::layer_norm_row(m, D, e.n2_w, e.n2_b, eps_);
    }

    // Self attention of all L tokens from qkv_ into attn_, one head per task.
    void attention_full(float scale) {
        const int64_t L = L_, D = D_, D3 = 3 * D_;
        const float* qkv = qkv_.data();
        float* out = attn_.data();
        auto head = [&](int64_t hd) {
            float* P = scores_.data() + hd * L * L;
            gemm<float>(false, true, L, L, dh_, scale, qkv + hd * dh_, D3, qkv + D + hd * dh_, D3, 0.0f, P, L);
            for (int64_t i = 0; i < L; ++i) detail::softmax_row(P + i * L, L);
            gemm<float>(false, false, L, dh_, L, 1.0f, P, L, qkv + 2 * D + hd * dh_, D3, 0.0f, out + hd * dh_, D);
        };
        detail::for_rows(nh_, 2 * L * L * dh_, head);
    }

    // The LSTM stack over the S frames ending at t (zero state), then the head -> out_.
    void run_lstm(int64_t t) {
        const int64_t S = S_, H = H_, G = G_;
        float* gates = gates_.data();
        float* y_in = y_a_.data();
        float* y_out = y_b_.data();
        for (int64_t l = 0; l < nls_; ++l) {
            const LstmLayer& w = lstm_[static_cast<size_t>(l)];
            if (l == 0) {
                for (int64_t k = 0; k < S; ++k) {
                    const int64_t f = std::max<int64_t>(t - S + 1 + k, 0);
                    std::copy(gx0_ring_.data() + (f % S) * G, gx0_ring_.data() + (f % S + 1) * G, gates + k * G);
                }
            } else {
                gemm<float>(false, true, S, G, H, 1.0f, y_in, H, w.w_ih, H, 0.0f, gates, G);
            }
            const float* bias = bias_.data() + l * G;
            float* c = c_.data();
            for (int64_t k = 0; k < S; ++k) {
                const float* rec = nullptr;
                if (k > 0) {
                    detail::gemv(w.w_hh, y_out + (k - 1) * H, rec_.data(), G, H);
                    rec = rec_.data();
                }
                nn::detail::lstm_cell_forward<float>(H, H, gates + k * G, bias, rec, H, k > 0 ? c : nullptr, c, y_out + k * H);
            }
            std::swap(y_in, y_out);
        }
        // y_in: the last layer's outputs [S, H]
        detail::gemv(head_w_, y_in + (S - 1) * H, out_.data(), model::kPoseDim, H);
        detail::add_row(out_.data(), head_b_, model::kPoseDim);
    }

    ModelBundle bundle_;
    bool emb_ = false;
    int64_t S_ = 0, H_ = 0, G_ = 0, nls_ = 0, E_ = 0, I0_ = 0;
    int64_t D_ = 0, W_ = 0, L_ = 0, nh_ = 1, dh_ = 1, Ff_ = 0;
    nn::Activation act_ = nn::Activation::gelu;
    float eps_ = 1e-5f;
    int64_t t_ = 0;
    const float *emb_w_ = nullptr, *emb_b_ = nullptr, *head_w_ = nullptr, *head_b_ = nullptr;
    const float *in_w_ = nullptr, *in_b_ = nullptr, *token_ = nullptr;
    std::vector<EncLayer> enc_;
    std::vector<LstmLayer> lstm_;
    Tensor<float> bias_, pe_, hin_ring_, x_, x1_, qkv_, scores_, attn_, ff_, q0_, latent_;
    Tensor<float> in0_, gx0_ring_, gates_, rec_, y_a_, y_b_, c_, out_;
};

}  // namespace sparsepose::runtime
