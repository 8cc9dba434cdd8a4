#pragma once
// StreamingPipeline: per-frame causal inference of a tracker model (runtime/model_bundle.hpp), the
// interface the Tracker uses. step(X_t) reproduces eval::SequenceModelPredictor::predict_6d frame by frame
// (window padding by repeating frame 0 at a cold start, Eq. 4-7 per frame, zero LSTM state per window),
// within float rounding; ReferencePipeline (reference_pipeline.hpp) is the plain path it is tested against.
// N STREAMS: StreamingPipeline(bundle, N) runs N independent streams (one server tracking N users) in one
// step: step() takes N frames [N, 54] and returns [N, 132]; every product then has N times the rows (the
// encoder's M = 61 N at paper size), which the packed GEMM runs at a higher share of the peak. Each stream's
// rows are computed by the same microkernels as a single stream's, so the outputs equal N single pipelines
// (bit for bit on the AVX paths; tests/test_core_kernels.cpp). Each stream has its own frame count: step(x,
// active) advances only the streams marked active (the others' rows are computed and ignored), so streams
// may start, pause and reset at different times (runtime/tracker_batch.hpp: one push per user per tick).
//
// Shapes (D = d_model, W = encoder window, L = W + 1 tokens, nh heads of dh = D / nh, Ff = feed-forward,
// E = embedding_dim, S = sequence window, H = LSTM hidden, G = 4H, I0 = 54 + E (54 without the embedding)):
//   per frame, computed ONCE and kept in rings (they do not depend on the window position):
//     h_in[t]  = W_in X_t + b_in                         [D]       ring of W    (the PE is added after it)
//     u[t]     = X_t (W_qkv,0 W_in)^T                    [3D]      ring of W    (layer 0's q | k | v less a
//                                                                  per-position offset: compose_first_qkv)
//     M*_t     = sparse encoder over the window ending at t  [D]
//     E_t      = W_e M*_t + b_e                          [E]       (Eq. in Fig. 2)
//     gx0[t]   = W_ih0 [n(X_t) | E_t]                    [G]       ring of S    (n = Eq. 4-7, per frame only)
//   per frame, over the window:
//     tokens   = [latent_token ; h_in[t-W+1 .. t]] + PE[0 .. W]     [L, D]
//     layers 0 .. nl-2 in full (post-norm): qkv [L, 3D] = tokens W_qkv^T + b (layer 0: u[f] + offset, no product); per head P = softmax(Q K^T / sqrt(dh))
//       [L, L], O = P V; out_proj; norm1; FF [L, Ff]; norm2
//     last layer: only the latent token's row: q [D] of token 0, its attention over the L tokens with the
//       keys and values never formed (per head u = W_k^T q, s_j = x_j . u + q . b_k, z = sum_j P_j x_j,
//       o = W_v z + b_v: kernels::projected_attention, float32 at both precisions), out_proj, norm1, FF and
//       norm2 of one row -> M*_t
//     LSTM layer 0: S steps from zero state over gx0 of frames t-S+1 .. t (+ b_ih + b_hh + W_hh h_{k-1});
//     layers l > 0: the input W_ih_l y_{l-1}, then the recurrence; only the last step's h reaches the head:
//     out [132] = W_head h_{S-1} + b_head (raw 6D): StreamingLstm (streaming_lstm.hpp). The windows ending at
//     t .. t+S-2 all take frame t-1, so it keeps them in flight: per frame and layer one [S, H] x [H, 4H]
//     product advances them all by frame t-1, instead of S - 1 one-row products per window; it needs nothing
//     of frame t, so it runs beside the encoder's feed-forward products (layer l's as the side task of
//     encoder layer l's linear1: the calling thread runs it while the other thread starts on the product's
//     column groups, no fork / join of its own); then the window ending at t takes frame t, after gx0[t].
// Everything runs on buffers allocated in the constructor, through the kernel library (core/kernels/: the
// same layer norm, softmax, activation, attention and LSTM cell as the training ops), no tape, no Var, no
// Tensor allocation in step(). Weights: read through the layers' typed weights views (nn::LinearWeights,
// nn::TransformerEncoderLayerWeights, nn::LstmWeights) and packed ONCE here into the GEMM microkernel's
// panel layout (kernels::PackedWeights); every product of a weight is kernels::gemm_packed, on the kernel
// path chosen at run time (kernels/cpu.hpp). The packed copies follow the weights as they were when the
// pipeline was built (build a new pipeline after changing a model's weights).
// Precision (kernels/bf16.hpp): fp32 (default) or bf16. With bf16 the products of the sparse encoder's
// transformer layers (q | k | v, out_proj, linear1, linear2 over the L tokens: about 97 % of the frame's
// multiply-adds at paper size; layer 0's q | k | v is the composed per-frame product u[t], float32) keep
// their weights in bfloat16 and run vdpbf16ps with float32 sums. The rest stays float32, chosen by measurement (docs/tracker.md, "Precision"): the LSTM and the head in bf16 made the
// demo model's jitter 36 % higher and its joints 7 x further from fp32 for 0.4 ms of a 13 ms frame; the
// 1-row input and embedding products (W_in of the raw positions, W_e) cost nothing measurable in fp32.
// Layer norms, softmax, activations and the LSTM cell are float32 in both. Needs AVX512_BF16 (checked
// here: a clear error without it).
// Threads: gemm_packed's column groups, the attention heads and the row passes are chunks of
// core/thread_pool.hpp's parallel_chunks (the library's WorkerPool by default): the calling thread never
// waits for a worker that has not started, and every value is computed by the same serial code whoever
// runs it, so results do not depend on the thread count.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "../core/error.hpp"
#include "../core/gemm.hpp"
#include "../core/kernels.hpp"
#include "../core/parallel.hpp"
#include "../core/thread_pool.hpp"
#include "../core/tensor.hpp"
#include "../data/sparse_signals.hpp"
#include "../nn/lstm_op.hpp"
#include "../nn/transformer_encoder.hpp"
#include "../nn/positional_encoding.hpp"
#include "model_bundle.hpp"
#include "packed_linear.hpp"
#include "streaming_lstm.hpp"

namespace sparsepose::runtime {

namespace detail {

// Below this much work (about a multiply-add or a cheap element op each) a pass stays on one thread: a
// fork/join costs 1-2 us with warm threads, and on a busy machine a second thread may not run at once.
inline constexpr double kParallelMinWork = double(1 << 17);

// A chunk of a row pass holds at least this much work: with one row per chunk, the claims of 488 layer-norm
// rows (8 streams) on the pool's one shared counter cost more than the rows themselves (2 threads were
// twice as slow as 1).
inline constexpr double kRowChunkMinWork = double(1 << 15);

// Row passes over n rows: split across threads above kParallelMinWork, in chunks of consecutive rows of at
// least kRowChunkMinWork work (chunks of parallel_chunks, core/thread_pool.hpp: each row computed by the
// same code whichever thread runs it).
template <class Fn>
void for_rows(int64_t n, int64_t work_per_row, Fn&& fn) {
    const int nt = num_threads();
    if (nt > 1 && n > 1 && double(n) * double(work_per_row) >= kParallelMinWork) {
        const int64_t per = std::max<int64_t>(1, int64_t(kRowChunkMinWork / double(std::max<int64_t>(work_per_row, 1))));
        parallel_chunks((n + per - 1) / per, nt, [&](int64_t c) {
            for (int64_t r = c * per, end = std::min(n, r + per); r < end; ++r) fn(r);
        });
        return;
    }
    for (int64_t r = 0; r < n; ++r) fn(r);
}

}  // namespace detail

class StreamingPipeline {
public:
    // streams: N independent streams stepped together (see the top of this file); >= 1.
    // precision: the weights' format for the products (see the top of this file).
    explicit StreamingPipeline(const ModelBundle& bundle, int64_t streams = 1,
                               kernels::Precision precision = kernels::Precision::fp32)
        : bundle_(bundle), N_(streams), precision_(precision) {
        if (!bundle_.seq) fail("StreamingPipeline: the model bundle has no sequence model");
        if (N_ < 1 || N_ > 4096) fail("StreamingPipeline: streams must be in 1 .. 4096, got ", N_);
        if (precision_ == kernels::Precision::bf16)
            kernels::require_bf16(kernels::kernel_path(),
                                  "StreamingPipeline (--precision bf16 / TrackerOptions::precision)");
        const model::SequenceModel<float>& seq = *bundle_.seq;
        emb_ = seq.uses_motion_embedding();
        if (emb_ && !bundle_.sparse) fail("StreamingPipeline: the sequence model uses motion embeddings but the bundle has no sparse encoder");
        S_ = bundle_.sequence_window();
        if (S_ < 1) fail("StreamingPipeline: sequence window must be >= 1, got ", S_);
        E_ = emb_ ? seq.embedding_dim() : 0;
        I0_ = F + E_;
        if (emb_) pack(*seq.embedding(), seq.latent_dim(), E_, emb_w_, kernels::Precision::fp32);
        lstm_ = StreamingLstm(seq, N_, S_, I0_);

        if (emb_) {
            const model::SparseMotionEncoder<float>& sp = *bundle_.sparse;
            const model::TransformerConfig& tc = sp.config();
            D_ = tc.d_model;
            W_ = sp.window();
            L_ = W_ + 1;
            nh_ = tc.heads;
            dh_ = D_ / nh_;
            Ff_ = tc.feedforward;
            const model::MotionEncoder<float>& me = sp.encoder();
            pack(me.input(), F, D_, in_, kernels::Precision::fp32);
            token_ = me.latent_token().value.data();
            const int64_t nl = me.transformer().num_layers();
            for (int64_t l = 0; l < nl; ++l) {
                const nn::TransformerEncoderLayerWeights<float> w = me.transformer().layer(l).weights();
                if (w.norm_first)
                    fail("StreamingPipeline: ", w.self_attn.name, ": pre-norm layers (norm_first) are not supported by the runtime");
                if (w.self_attn.embed_dim != D_ || w.self_attn.heads != nh_ || w.linear1.out != Ff_)
                    fail("StreamingPipeline: ", w.self_attn.name, ": layer sizes (E ", w.self_attn.embed_dim, ", heads ",
                         w.self_attn.heads, ", feedforward ", w.linear1.out, ") do not match the config (", D_, ", ", nh_,
                         ", ", Ff_, ")");
                EncLayer e;
                const bool last = l + 1 == nl;
                // Full layers: one product into q | k | v. The last layer: q of the latent token alone; its keys
                // and values are never formed (kernels::projected_attention reads W_k and W_v unpacked).
                kernels::pack_weights(w.self_attn.in_proj_weight, last ? D_ : 3 * D_, D_, D_, e.qkv, w.self_attn.name,
                                      precision_);
                e.w_kv = w.self_attn.in_proj_weight + D_ * D_;
                e.b_qkv = w.self_attn.in_proj_bias;
                pack(w.self_attn.out_proj, D_, D_, e.out, precision_);
                pack(w.linear1, D_, Ff_, e.ff1, precision_);
                pack(w.linear2, Ff_, D_, e.ff2, precision_);
                e.norm1 = w.norm1;
                e.norm2 = w.norm2;
                e.act = kernels_activation(w.activation);
                enc_.push_back(std::move(e));
            }
            // Each head's q | k | v product and attention in one chunk (gemm_packed_per_head) where the head
            // is whole column groups of the product (dh a multiple of 64: the paper size's 128).
            heads_fused_ = dh_ % (kernels::kGroupPanels * kernels::kPanel) == 0;
            pe_ = nn::sinusoidal_table<float>(L_, D_);
            if (nl >= 2) compose_first_qkv(me.input().weights(), me.transformer().layer(0).weights().self_attn);
            hin_ring_ = Tensor<float>(Shape{N_, W_, D_});
            x_ = Tensor<float>(Shape{N_ * L_, D_});
            x1_ = Tensor<float>(Shape{N_ * L_, D_});
            qkv_ = Tensor<float>(Shape{N_ * L_, 3 * D_});
            // The attention's scratch per task slot: its weights P [L, L], then the workspace of its two
            // products (sparsepose::gemm would otherwise grow a buffer of the thread that runs it, on a pool
            // thread's first attention, which may come in the middle of a stream). A slot per head when each
            // head is one chunk (all streams in turn), else per (stream, head); the last layer's one query:
            // P [L], u [D] and z [D] (kernels::projected_attention) per (stream, head).
            attn_slot_floats_ = L_ * L_ + kernels::attention_workspace_floats(L_, L_, dh_);
            attn_scratch_ = Tensor<float>(Shape{heads_fused_ ? nh_ : N_ * nh_, attn_slot_floats_});
            last_scratch_ = Tensor<float>(Shape{N_ * nh_, L_ + 2 * D_});
            attn_ = Tensor<float>(Shape{N_ * L_, D_});
            ff_ = Tensor<float>(Shape{N_ * L_, Ff_});
            q0_ = Tensor<float>(Shape{N_, D_});
            latent_ = Tensor<float>(Shape{N_, D_});
        }
        in0_ = Tensor<float>(Shape{N_, I0_});
        frames_.assign(static_cast<size_t>(N_), 0);
        if (emb_) hin_new_ = Tensor<float>(Shape{N_, D_});
        out_ = Tensor<float>(Shape{N_, model::kPoseDim});
    }

    // Forget history (of every stream); the next step() is a cold start.
    void reset() { std::fill(frames_.begin(), frames_.end(), int64_t(0)); }
    // Forget the history of stream n only.
    void reset_stream(int64_t n) {
        if (n < 0 || n >= N_) fail("StreamingPipeline::reset_stream: stream ", n, " is not in 0 .. ", N_ - 1);
        frames_[static_cast<size_t>(n)] = 0;
    }

    // sparse_raw: [N, 54], for each stream the 54 raw sparse signals X_t of its newest 30 fps frame (paper
    // layout, internal Y-up frame, as data::sparse_signal_frame gives). Returns [N, 132]: per stream the raw
    // 6D values (22 joints x 6, canonical columns layout) for this frame; valid until the next step() /
    // reset(). active: null (every stream steps) or N flags; a stream whose flag is 0 does not advance, and
    // its input row (which must still be finite) and output row mean nothing. Allocates nothing.
    const float* step(const float* sparse_raw, const uint8_t* active = nullptr) {
        if (sparse_raw == nullptr)
            fail("StreamingPipeline::step: null input (need the 54 sparse signals of a frame for each of the ", N_,
                 " streams)");
        const int64_t N = N_;
        auto stepping = [active](int64_t n) { return active == nullptr || active[n] != 0; };
        float* in0 = in0_.data();
        for (int64_t n = 0; n < N; ++n) std::copy(sparse_raw + n * F, sparse_raw + (n + 1) * F, in0 + n * I0_);
        // The LSTM's windows in flight take frame t-1 (streaming_lstm.hpp): that needs nothing of this frame,
        // so its layers run beside the encoder's full layers (encode_window), the rest after it.
        const bool windows_advance = lstm_.begin_step(frames_.data(), active);
        lstm_early_ = emb_ && windows_advance ? std::min<int64_t>(lstm_.layers(), int64_t(enc_.size()) - 1) : 0;
        if (emb_) {
            // h_in[t] = W_in X_t + b_in (raw signals), into each stepping stream's ring at its own frame t
            kernels::gemm_packed(N, sparse_raw, F, in_.w, in_.b, false, hin_new_.data(), D_);
            for (int64_t n = 0; n < N; ++n)
                if (stepping(n))
                    std::copy(hin_new_.data() + n * D_, hin_new_.data() + (n + 1) * D_,
                              hin_ring_.data() + (n * W_ + frame(n) % W_) * D_);
            if (composed_) {  // u[t] = X_t (W_qkv W_in)^T: layer 0's q | k | v of this frame's token, less its offset
                const int64_t D3 = 3 * D_;
                kernels::gemm_packed(N, sparse_raw, F, qkv0_w_, nullptr, false, qkv0_new_.data(), D3);
                for (int64_t n = 0; n < N; ++n)
                    if (stepping(n))
                        std::copy(qkv0_new_.data() + n * D3, qkv0_new_.data() + (n + 1) * D3,
                                  qkv0_ring_.data() + (n * W_ + frame(n) % W_) * D3);
            }
            encode_window();  // -> latent_ (M*_t) [N, D]
            // E_t = W_e M*_t + b_e, into in0[:, 54 ..]
            kernels::gemm_packed(N, latent_.data(), D_, emb_w_.w, emb_w_.b, false, in0 + F, I0_);
        }
        for (int64_t n = 0; n < N; ++n)
            data::normalize_global_positions(in0 + n * I0_, 1, data::SignalLayout::paper);  // Eq. 4-7 (54 values)
        lstm_.finish_step(in0, lstm_early_, out_.data());  // the LSTM stack over the window ending at t, the head
        for (int64_t n = 0; n < N; ++n)
            if (stepping(n)) ++frames_[static_cast<size_t>(n)];
        return out_.data();
    }

    int64_t streams() const { return N_; }
    kernels::Precision precision() const { return precision_; }

    // Frames stepped since the start / reset of stream n (of stream 0 by default).
    int64_t frames_seen(int64_t n = 0) const { return frames_[static_cast<size_t>(n)]; }
    int64_t sequence_window() const { return S_; }
    int64_t encoder_window() const { return W_; }
    const body::Skeleton& skeleton() const { return bundle_.skeleton; }
    const model::ModelConfig& config() const { return bundle_.seq_config.model; }
    const ModelBundle& bundle() const { return bundle_; }

private:
    static constexpr int64_t F = data::kSparseSignalSize;

    struct EncLayer {
        kernels::PackedWeights qkv;  // [3D, D] (full layers) or the q rows [D, D] (the last layer)
        const float* w_kv = nullptr;  // the k | v rows [2D, D] of in_proj_weight, unpacked (read by the last layer)
        const float* b_qkv = nullptr;
        PackedLinear out, ff1, ff2;
        nn::LayerNormWeights<float> norm1, norm2;
        kernels::Activation act = kernels::Activation::gelu;
    };

    static kernels::Activation kernels_activation(nn::Activation a) {
        switch (a) {
            case nn::Activation::relu: return kernels::Activation::relu;
            case nn::Activation::gelu: return kernels::Activation::gelu;
            case nn::Activation::gelu_tanh: return kernels::Activation::gelu_tanh;
        }
        return kernels::Activation::gelu;
    }
    static void pack(const nn::Linear<float>& layer, int64_t in, int64_t out, PackedLinear& dst,
                     kernels::Precision precision) {
        pack_linear(layer.weights(), in, out, dst, precision);
    }
    static void pack(const nn::LinearWeights<float>& w, int64_t in, int64_t out, PackedLinear& dst,
                     kernels::Precision precision) {
        pack_linear(w, in, out, dst, precision);
    }

    // The frame index t this step computes for stream n (its frames so far).
    int64_t frame(int64_t n) const { return frames_[static_cast<size_t>(n)]; }

    // Layer 0's q | k | v without its 61-row product. Its input row k + 1 is x = W_in X_f + b_in + PE[k + 1]
    // (f the frame at that window position) and row 0 is token + PE[0], so, with the matrices multiplied out
    // once here (in double, then rounded to float):
    //   qkv0[k + 1] = X_f Wc^T + off[k + 1],  Wc = W_qkv W_in [3D, 54],  off[k + 1] = W_qkv (b_in + PE[k + 1]) + b_qkv
    //   qkv0[0]     = off[0] = W_qkv (token + PE[0]) + b_qkv
    // u[f] = X_f Wc^T is computed once per frame (a 54-deep product) and kept in a ring like h_in. The same
    // values as the product over the window, within float rounding (the sums are grouped differently); in
    // bf16 this product stays float32. Only when layer 0 is a full layer (2 or more layers).
    void compose_first_qkv(const nn::LinearWeights<float>& input, const nn::MultiheadAttentionWeights<float>& attn) {
        const int64_t D = D_, D3 = 3 * D_;
        const float* wq = attn.in_proj_weight;  // [3D, D]
        qkv0_source_ = Tensor<float>(Shape{D3, F});
        qkv0_offset_ = Tensor<float>(Shape{L_, D3});
        for (int64_t r = 0; r < D3; ++r) {
            const float* wr = wq + r * D;
            for (int64_t c = 0; c < F; ++c) {
                double a = 0;
                for (int64_t j = 0; j < D; ++j) a += double(wr[j]) * double(input.weight[j * F + c]);
                qkv0_source_.data()[r * F + c] = float(a);
            }
            for (int64_t k = 0; k < L_; ++k) {
                double a = attn.in_proj_bias ? double(attn.in_proj_bias[r]) : 0.0;
                for (int64_t j = 0; j < D; ++j) {
                    const double xk = k == 0 ? double(token_[j]) : (input.bias ? double(input.bias[j]) : 0.0);
                    a += double(wr[j]) * (xk + double(pe_.data()[k * D + j]));
                }
                qkv0_offset_.data()[k * D3 + r] = float(a);
            }
        }
        kernels::pack_weights(qkv0_source_.data(), D3, F, F, qkv0_w_, attn.name + " x " + input.name);
        qkv0_ring_ = Tensor<float>(Shape{N_, W_, D3});
        qkv0_new_ = Tensor<float>(Shape{N_, D3});
        composed_ = true;
    }

    // Head hd's q, k and v columns of layer 0's qkv [N L, 3D] from the ring of u and the offsets
    // (compose_first_qkv).
    void first_qkv_from_ring(float* qkv, int64_t hd) const {
        const int64_t L = L_, D3 = 3 * D_;
        const float* off = qkv0_offset_.data();
        for (int64_t n = 0; n < N_; ++n) {
            const int64_t t = frame(n);
            float* qs = qkv + n * L * D3;
            for (int64_t part = 0; part < 3; ++part) {
                const int64_t j0 = part * D_ + hd * dh_, j1 = j0 + dh_;
                std::copy(off + j0, off + j1, qs + j0);
                for (int64_t k = 0; k < W_; ++k) {
                    const int64_t f = std::max<int64_t>(t - W_ + 1 + k, 0);
                    const float* u = qkv0_ring_.data() + (n * W_ + f % W_) * D3;
                    const float* o = off + (k + 1) * D3;
                    float* row = qs + (k + 1) * D3;
                    for (int64_t j = j0; j < j1; ++j) row[j] = u[j] + o[j];
                }
            }
        }
    }

    // The sparse encoder over frames t-W+1 .. t (padded by frame 0) of every stream (t = frame(n)) -> latent_ [N, D].
    void encode_window() {
        const int64_t L = L_, D = D_, D3 = 3 * D_, N = N_, R = N_ * L_;  // R: token rows of all streams
        float* x = x_.data();
        const float* pe = pe_.data();
        for (int64_t n = 0; n < N; ++n) {
            const int64_t t = frame(n);
            float* xs = x + n * L * D;
            for (int64_t j = 0; j < D; ++j) xs[j] = token_[j] + pe[j];
            for (int64_t k = 0; k < W_; ++k) {
                const int64_t f = std::max<int64_t>(t - W_ + 1 + k, 0);
                const float* h = hin_ring_.data() + (n * W_ + f % W_) * D;
                float* xr = xs + (k + 1) * D;
                const float* pr = pe + (k + 1) * D;
                for (int64_t j = 0; j < D; ++j) xr[j] = h[j] + pr[j];
            }
        }
        const float scale = 1.0f / std::sqrt(static_cast<float>(dh_));
        const int64_t nl = static_cast<int64_t>(enc_.size());
        float* x1 = x1_.data();
        float* ff = ff_.data();
        float* attn = attn_.data();
        for (int64_t l = 0; l + 1 < nl; ++l) {
            const EncLayer& e = enc_[static_cast<size_t>(l)];
            float* qkv = qkv_.data();
            // Self attention of stream n's L tokens in head hd.
            auto attend = [&](int64_t n, int64_t hd) {
                const float* qs = qkv + n * L * D3 + hd * dh_;
                float* slot = attn_scratch_.data() + (heads_fused_ ? hd : n * nh_ + hd) * attn_slot_floats_;
                kernels::attention_head(L, L, dh_, scale, qs, D3, qs + D, D3, qs + 2 * D, D3, attn + n * L * D + hd * dh_, D,
                                        slot, slot + L * L);
            };
            if (heads_fused_) {
                // One chunk per head: its q | k | v columns (layer 0: from the ring), then its attention, on one
                // thread (kernels::gemm_packed_per_head).
                auto per_head = [&](int64_t hd) {
                    for (int64_t n = 0; n < N; ++n) attend(n, hd);
                };
                if (l == 0 && composed_)
                    detail::for_rows(nh_, N * L * (3 + 2 * L) * dh_, [&](int64_t hd) {
                        first_qkv_from_ring(qkv, hd);
                        per_head(hd);
                    });
                else
                    kernels::gemm_packed_per_head(R, x, D, e.qkv, e.b_qkv, qkv, D3, 3, nh_, per_head);
            } else {
                if (l == 0 && composed_)
                    for (int64_t hd = 0; hd < nh_; ++hd) first_qkv_from_ring(qkv, hd);
                else
                    kernels::gemm_packed(R, x, D, e.qkv, e.b_qkv, false, qkv, D3);
                // one (stream, head) per task
                detail::for_rows(N * nh_, 2 * L * L * dh_, [&](int64_t i) { attend(i / nh_, i % nh_); });
            }
            // x1 = norm1(x + out_proj(attn))
            kernels::gemm_packed(R, attn, D, e.out.w, e.out.b, false, x1, D);
            detail::for_rows(R, 4 * D, [&](int64_t r) {
                kernels::layer_norm_row(D, x1 + r * D, x + r * D, e.norm1.weight, e.norm1.bias, e.norm1.eps, x1 + r * D);
            });
            // x = norm2(x1 + linear2(act(linear1(x1))))
            // (beside it, on this thread while the other starts on the product: LSTM layer l's windows take
            // frame t-1, StreamingLstm::advance)
            if (l < lstm_early_)
                kernels::gemm_packed_activation_beside(R, x1, D, e.ff1.w, e.ff1.b, e.act, ff, Ff_,
                                                       [this, l] { lstm_.advance(l); });
            else
                kernels::gemm_packed_activation(R, x1, D, e.ff1.w, e.ff1.b, e.act, ff, Ff_);
            kernels::gemm_packed(R, ff, Ff_, e.ff2.w, e.ff2.b, false, x, D);
            detail::for_rows(R, 4 * D, [&](int64_t r) {
                kernels::layer_norm_row(D, x + r * D, x1 + r * D, e.norm2.weight, e.norm2.bias, e.norm2.eps, x + r * D);
            });
        }
        // Last layer: only each stream's latent token (row 0 of its L rows) is used: one query over L keys,
        // whose keys and values are never formed (kernels::projected_attention).
        const EncLayer& e = enc_.back();
        float* q = q0_.data();                                   // [N, D]
        kernels::gemm_packed(N, x, L * D, e.qkv, e.b_qkv, false, q, D);  // the token rows: stride L D
        float* o = attn;                                         // rows 0 .. N-1: the attention outputs [N, D]
        const float* wk = e.w_kv;                                // [D, D]: head hd's rows hd dh .. (hd + 1) dh - 1
        const float* wv = e.w_kv + D * D;
        const float* bk = e.b_qkv ? e.b_qkv + D : nullptr;
        const float* bv = e.b_qkv ? e.b_qkv + 2 * D : nullptr;
        detail::for_rows(N * nh_, 2 * (L + dh_) * D, [&](int64_t i) {
            const int64_t n = i / nh_, hd = i % nh_, h0 = hd * dh_;
            float* p = last_scratch_.data() + i * (L + 2 * D);  // P [L], u [D], z [D]
            kernels::projected_attention(L, D, dh_, scale, q + n * D + h0, x + n * L * D, D, wk + h0 * D,
                                         bk ? bk + h0 : nullptr, wv + h0 * D, bv ? bv + h0 : nullptr, D, o + n * D + h0,
                                         p + L, p + L + D, p);
        });
        float* m = latent_.data();
        kernels::gemm_packed(N, o, D, e.out.w, e.out.b, false, x1, D);
        for (int64_t n = 0; n < N; ++n)
            kernels::layer_norm_row(D, x1 + n * D, x + n * L * D, e.norm1.weight, e.norm1.bias, e.norm1.eps, x1 + n * D);
        kernels::gemm_packed_activation(N, x1, D, e.ff1.w, e.ff1.b, e.act, ff, Ff_);
        kernels::gemm_packed(N, ff, Ff_, e.ff2.w, e.ff2.b, false, m, D);
        for (int64_t n = 0; n < N; ++n)
            kernels::layer_norm_row(D, m + n * D, x1 + n * D, e.norm2.weight, e.norm2.bias, e.norm2.eps, m + n * D);
    }

    ModelBundle bundle_;
    int64_t N_ = 1;  // streams
    kernels::Precision precision_ = kernels::Precision::fp32;
    bool emb_ = false;
    int64_t S_ = 0, E_ = 0, I0_ = 0;
    int64_t D_ = 0, W_ = 0, L_ = 0, nh_ = 1, dh_ = 1, Ff_ = 0;
    std::vector<int64_t> frames_;  // per stream: frames stepped since its start / reset
    PackedLinear emb_w_, in_;
    const float* token_ = nullptr;
    std::vector<EncLayer> enc_;
    Tensor<float> pe_, hin_ring_, x_, x1_, qkv_, attn_scratch_, last_scratch_, attn_, ff_, q0_, latent_;
    int64_t attn_slot_floats_ = 0;  // attn_scratch_'s row: P [L, L] + the attention's workspace
    Tensor<float> in0_, hin_new_, out_;
    StreamingLstm lstm_;  // the LSTM stack and the head over the window ending at t
    int64_t lstm_early_ = 0;  // this step: LSTM layers advanced beside the encoder (step, encode_window)
    bool heads_fused_ = false;  // full layers: q | k | v and attention per head (encode_window)
    // Layer 0's composed q | k | v (compose_first_qkv): Wc [3D, 54] packed, the offsets [L, 3D], the ring of u.
    bool composed_ = false;
    kernels::PackedWeights qkv0_w_;
    Tensor<float> qkv0_source_, qkv0_offset_, qkv0_ring_, qkv0_new_;
};

}  // namespace sparsepose::runtime
