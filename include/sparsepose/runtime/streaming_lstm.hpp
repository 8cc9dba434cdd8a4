#pragma once
// StreamingLstm: the sequence model's LSTM stack and output head inside a StreamingPipeline (pipeline.hpp),
// per frame over N independent streams. Each frame t of a stream is predicted from the window of its last S
// frames, run from a zero LSTM state (frame 0 repeated before a stream's start), exactly as
// eval::SequenceModelPredictor computes it; only the last step's h reaches the head.
//
// Shapes (S = sequence window, H = LSTM hidden, G = 4H, I0 = the first layer's input: 54 + E, or 54):
//   in0 [N, I0]        this frame's input rows [n(X_t) | E_t], given to finish_step
//   gx0[t] [G]         W_ih0 in0_t, computed once per frame, in a ring of S per stream
//   windows in flight  h and c [layer, stream, slot e % S, H]
//   out [N, 132]       W_head h_{S-1} + b_head (raw 6D)
//
// WINDOWS IN FLIGHT. The windows share no state, but the S - 1 windows ending at t .. t+S-2 all take frame
// t-1, each at its own step. So each stream keeps them, window W_e (frames e-S+1 .. e) in slot e % S. Per
// frame:
//   advance(l): the windows ending at t .. t+S-2 take frame t-1 (the one ending at t+S-2 from zero state):
//     one product over the slots' h per layer, S rows per stream, where one window at a time would run S-1
//     one-row products that each read W_hh again (a 1 x H x 4H product is bound by the cache, not the
//     multiply-adds). It needs nothing of frame t, so the pipeline runs it beside its encoder (layer l's
//     beside encoder layer l's linear1).
//   finish_step: the window ending at t takes frame t, every layer, then the head.
// A stream's FIRST frame runs the plain order instead (layer by layer, steps 0 .. S-1 of the window frame 0
// repeated) and fills its slots on the way: the window ending at e (1 <= e <= S-2) has taken S-1-e copies
// of frame 0 by frame 1, which is step S-2-e of that run. Those S-1 steps depend on each other, so a
// stream's first frame costs the old per-window order once; streams already running beside it take the
// windows in flight as usual.
// Every step takes the same inputs in the same order as one window from zero state, and every row of a
// product is computed by the same microkernel whatever the row count, so on the AVX paths the outputs are
// the same bits as the plain order's (tests/test_core_kernels.cpp checks pauses, resets and cold starts
// beside warm streams against ReferencePipeline).
//
// Per step the pipeline calls begin_step (before its encoder), advance(l) for the layers it runs early,
// then finish_step. Everything runs on buffers allocated in the constructor, float32 at every precision
// (docs/tracker.md, "Precision").
#include <algorithm>
#include <cstdint>
#include <string>
#include <vector>

#include "../core/error.hpp"
#include "../core/kernels.hpp"
#include "../core/tensor.hpp"
#include "../model/sequence_model.hpp"
#include "../nn/lstm_op.hpp"
#include "packed_linear.hpp"

namespace sparsepose::runtime {

class StreamingLstm {
public:
    StreamingLstm() = default;
    // seq: the sequence model (its LSTM and head are packed here; seq must outlive this); streams N >= 1;
    // window S >= 1; input_size I0: the width of in0's rows (54 + the motion embedding's size, or 54).
    StreamingLstm(const model::SequenceModel<float>& seq, int64_t streams, int64_t window, int64_t input_size)
        : N_(streams), S_(window), I0_(input_size) {
        const model::SequenceConfig& sc = seq.config();
        H_ = sc.hidden;
        G_ = 4 * H_;
        nls_ = sc.layers;
        const std::vector<nn::LstmWeights<float>> lw = seq.lstm().weights();
        layers_.resize(static_cast<size_t>(nls_));
        bias_ = Tensor<float>(Shape{nls_, G_});
        for (int64_t l = 0; l < nls_; ++l) {
            const nn::LstmWeights<float>& w = lw[static_cast<size_t>(l)];
            const int64_t in = l == 0 ? I0_ : H_;
            const std::string s = "lstm.weight_ih_l" + std::to_string(l), sh = "lstm.weight_hh_l" + std::to_string(l);
            check_shape(w.w_ih.value(), G_, in, s);
            check_shape(w.w_hh.value(), G_, H_, sh);
            kernels::pack_weights(w.w_ih.value().data(), G_, in, in, layers_[static_cast<size_t>(l)].w_ih, s);
            kernels::pack_weights(w.w_hh.value().data(), G_, H_, H_, layers_[static_cast<size_t>(l)].w_hh, sh);
            float* bl = bias_.data() + l * G_;
            const bool has_bias = w.b_ih.defined();
            for (int64_t j = 0; j < G_; ++j)
                bl[j] = has_bias ? w.b_ih.value().data()[j] + w.b_hh.value().data()[j] : 0.0f;
        }
        pack_linear(seq.head().weights(), H_, model::kPoseDim, head_, kernels::Precision::fp32);

        const int64_t N = N_, S = S_, H = H_, G = G_;
        gx0_new_ = Tensor<float>(Shape{N, G});
        gx0_ring_ = Tensor<float>(Shape{N, S, G});
        gates_ = Tensor<float>(Shape{N * S, G});
        rec_ = Tensor<float>(Shape{N * S, G});
        y_ = Tensor<float>(Shape{nls_ * N * S, H});
        c_ = Tensor<float>(Shape{nls_ * N, H});
        win_h_ = Tensor<float>(Shape{nls_ * N * S, H});
        win_c_ = Tensor<float>(Shape{nls_ * N * S, H});
        fin_in_ = Tensor<float>(Shape{N, H});
        fin_y_ = Tensor<float>(Shape{nls_ * N, H});
        fin_c_ = Tensor<float>(Shape{N, H});
        head_out_ = Tensor<float>(Shape{N, model::kPoseDim});
        warm_.assign(static_cast<size_t>(N), 0);
        plain_.assign(static_cast<size_t>(N), 0);
    }

    int64_t layers() const { return nls_; }

    // Before the step: frames [N] the frame t each stream computes (its frames so far; kept until
    // finish_step), active null (every stream steps) or N flags. Returns whether the windows in flight
    // advance this step (some stream steps past its first frame): then advance(l) may run before in0 exists.
    bool begin_step(const int64_t* frames, const uint8_t* active) {
        frames_ = frames;
        any_warm_ = any_plain_ = false;
        for (int64_t n = 0; n < N_; ++n) {
            const bool stepping = active == nullptr || active[n] != 0;
            // S = 1: no windows to keep, every frame is the plain order's one step
            const bool warm = stepping && frames[n] > 0 && S_ >= 2;
            warm_[static_cast<size_t>(n)] = warm;
            plain_[static_cast<size_t>(n)] = stepping && !warm;
            any_warm_ = any_warm_ || warm;
            any_plain_ = any_plain_ || (stepping && !warm);
        }
        return any_warm_;
    }

    // Layer l of the windows in flight takes frame t-1 (the streams past their first frame). After the same
    // for layer l-1; needs only begin_step.
    void advance(int64_t l) {
        if (!any_warm_) return;
        const int64_t S = S_, H = H_, G = G_, N = N_;
        const Layer& w = layers_[static_cast<size_t>(l)];
        float* gates = gates_.data();  // [N S, G]
        float* rec = rec_.data();      // [N S, G]
        float* h = win_h_.data() + l * N * S * H;
        float* c = win_c_.data() + l * N * S * H;
        // gates: layer 0 the ring's gx0 of frame t-1 in every slot; layer l > 0 the slots' new h of layer l-1
        // times W_ih. rec: the slots' h times W_hh. The products run over every slot (the free slot's and
        // the other streams' rows are not used).
        if (l == 0) {
            for (int64_t n = 0; n < N; ++n) {
                if (!warm_[static_cast<size_t>(n)]) continue;
                const float* g0 = gx0_ring_.data() + (n * S + (frame(n) - 1) % S) * G;
                for (int64_t s = 0; s < S; ++s) std::copy(g0, g0 + G, gates + (n * S + s) * G);
            }
        } else {
            kernels::gemm_packed(N * S, win_h_.data() + (l - 1) * N * S * H, H, w.w_ih, nullptr, false, gates, G);
        }
        kernels::gemm_packed(N * S, h, H, w.w_hh, nullptr, false, rec, G);
        for (int64_t n = 0; n < N; ++n) {
            if (!warm_[static_cast<size_t>(n)]) continue;
            const int64_t t = frame(n), fresh = (t + S - 2) % S, done = (t - 1) % S;  // done: the window ending at t-1
            for (int64_t s = 0; s < S; ++s) {
                if (s == done) continue;
                const int64_t r = n * S + s;
                const bool zero = s == fresh;
                kernels::lstm_cell<float>(H, H, gates + r * G, bias_.data() + l * G, zero ? nullptr : rec + r * G, H,
                                          zero ? nullptr : c + r * H, c + r * H, h + r * H);
            }
        }
    }

    // in0 [N, I0]: this frame's input rows (those of streams that do not step must be finite). advanced: the
    // layers advance() already ran this step (0 .. advanced-1). Runs the rest, then out [N, 132] for the
    // stepping streams (the other rows mean nothing).
    void finish_step(const float* in0, int64_t advanced, float* out) {
        const int64_t N = N_, S = S_, G = G_;
        kernels::gemm_packed(N, in0, I0_, layers_[0].w_ih, nullptr, false, gx0_new_.data(), G);
        for (int64_t n = 0; n < N; ++n)
            if (warm_[static_cast<size_t>(n)] || plain_[static_cast<size_t>(n)])
                std::copy(gx0_new_.data() + n * G, gx0_new_.data() + (n + 1) * G,
                          gx0_ring_.data() + (n * S + frame(n) % S) * G);
        for (int64_t l = advanced; l < nls_; ++l) advance(l);
        if (any_warm_) finish_windows(out);
        if (any_plain_) {
            // beside warm streams the head goes to scratch and only the plain streams' rows are kept
            float* dst = any_warm_ ? head_out_.data() : out;
            plain_order(dst);
            if (any_warm_)
                for (int64_t n = 0; n < N; ++n)
                    if (plain_[static_cast<size_t>(n)])
                        std::copy(dst + n * model::kPoseDim, dst + (n + 1) * model::kPoseDim, out + n * model::kPoseDim);
        }
        frames_ = nullptr;
    }

private:
    struct Layer {
        kernels::PackedWeights w_ih, w_hh;
    };

    static void check_shape(const Tensor<float>& w, int64_t rows, int64_t cols, const std::string& name) {
        if (w.rank() != 2 || w.dim(0) != rows || w.dim(1) != cols)
            fail("StreamingPipeline: model tensor '", name, "' must be [", rows, ", ", cols, "], got ", w.shape().str());
    }

    int64_t frame(int64_t n) const { return frames_[n]; }

    // gx0 of stream n's frame at window step k (frame t-S+1+k, frame 0 before the start) in the ring [G].
    const float* gx0_at(int64_t n, int64_t k) const {
        return gx0_ring_.data() + (n * S_ + std::max<int64_t>(frame(n) - S_ + 1 + k, 0) % S_) * G_;
    }

    // The window ending at t = frame(n) takes frame t (every layer; after advance), then the head -> out rows
    // of the warm streams. Its slot's h and c are read, not written (the window is done after this frame).
    // Only the warm streams' rows are filled and run through the cell; the products run over all N rows
    // (the others are left from earlier steps, finite, and not used).
    void finish_windows(float* out) {
        const int64_t S = S_, H = H_, G = G_, N = N_;
        float* gates = gates_.data();  // rows 0 .. N-1
        float* rec = rec_.data();
        float* hin = fin_in_.data();
        float* y = fin_y_.data();
        for (int64_t l = 0; l < nls_; ++l) {
            const Layer& w = layers_[static_cast<size_t>(l)];
            const float* h = win_h_.data() + l * N * S * H;
            const float* c = win_c_.data() + l * N * S * H;
            for (int64_t n = 0; n < N; ++n) {
                if (!warm_[static_cast<size_t>(n)]) continue;
                const int64_t r = n * S + frame(n) % S;
                std::copy(h + r * H, h + (r + 1) * H, hin + n * H);
                if (l == 0) std::copy(gx0_at(n, S - 1), gx0_at(n, S - 1) + G, gates + n * G);
            }
            if (l > 0) {
                kernels::gemm_packed(N, y + (l - 1) * N * H, H, w.w_ih, nullptr, false, gates, G);
            }
            kernels::gemm_packed(N, hin, H, w.w_hh, nullptr, false, rec, G);
            for (int64_t n = 0; n < N; ++n)
                if (warm_[static_cast<size_t>(n)])
                    kernels::lstm_cell<float>(H, H, gates + n * G, bias_.data() + l * G, rec + n * G, H,
                                              c + (n * S + frame(n) % S) * H, fin_c_.data() + n * H,
                                              y + (l * N + n) * H);
        }
        kernels::gemm_packed(N, y + (nls_ - 1) * N * H, H, head_.w, head_.b, false, out, model::kPoseDim);
    }

    // The plain order for the streams at their first frame (or every frame when S = 1): every layer's
    // steps 0 .. S-1 of the window (frame 0 repeated before the start), from zero state, then the head -> out.
    // Layer l > 0's input products for steps 0 .. S-2 are one product over rows 0 .. N S - 2 of y_{l-1}
    // [N S, H] (it reads the weight once for all streams; each stream's row S-1 but the last comes from an
    // older frame and is overwritten at step S-1). Only the plain streams' cells run; the other rows of the
    // products are not used.
    void plain_order(float* out) {
        const int64_t S = S_, H = H_, G = G_, N = N_, k = S_ - 1;
        float* gates = gates_.data();  // [N, S, G]
        for (int64_t l = 0; l < nls_; ++l) {
            if (S >= 2) {
                if (l == 0) {
                    for (int64_t n = 0; n < N; ++n)
                        if (plain_[static_cast<size_t>(n)])
                            for (int64_t j = 0; j < k; ++j) std::copy(gx0_at(n, j), gx0_at(n, j) + G, gates + (n * S + j) * G);
                } else {
                    kernels::gemm_packed(N * S - 1, y_.data() + (l - 1) * N * S * H, H, layers_[static_cast<size_t>(l)].w_ih,
                                         nullptr, false, gates, G);
                }
                for (int64_t j = 0; j < k; ++j) plain_step(l, j);
            }
        }
        // step S-1 (this frame) of every layer, after the steps before it of all layers
        for (int64_t l = 0; l < nls_; ++l) {
            if (l == 0) {
                for (int64_t n = 0; n < N; ++n)
                    if (plain_[static_cast<size_t>(n)]) std::copy(gx0_at(n, k), gx0_at(n, k) + G, gates + (n * S + k) * G);
            } else {
                const float* y_prev = y_.data() + (l - 1) * N * S * H;
                kernels::gemm_packed(N, y_prev + k * H, S * H, layers_[static_cast<size_t>(l)].w_ih, nullptr, false,
                                     gates + k * G, S * G);
            }
            plain_step(l, k);
        }
        const float* y_last = y_.data() + (nls_ - 1) * N * S * H;
        kernels::gemm_packed(N, y_last + k * H, S * H, head_.w, head_.b, false, out, model::kPoseDim);
    }

    // Step k of layer l in the plain order, its gates' input part already in gates_ rows k: rec [N, G] =
    // h_{k-1} W_hh^T (rows at stride S H), then the cell -> y_l row k, c_l. After step k a stream's first
    // frame has the prefix of k + 1 copies of frame 0 that the window ending at S-2-k has taken before
    // frame 1: copied into that slot.
    void plain_step(int64_t l, int64_t k) {
        const int64_t S = S_, H = H_, G = G_, N = N_;
        float* gates = gates_.data();
        float* y = y_.data() + l * N * S * H;
        float* c = c_.data() + l * N * H;
        if (k > 0)
            kernels::gemm_packed(N, y + (k - 1) * H, S * H, layers_[static_cast<size_t>(l)].w_hh, nullptr, false,
                                 rec_.data(), G);
        for (int64_t n = 0; n < N; ++n)
            if (plain_[static_cast<size_t>(n)])
                kernels::lstm_cell<float>(H, H, gates + (n * S + k) * G, bias_.data() + l * G,
                                          k > 0 ? rec_.data() + n * G : nullptr, H, k > 0 ? c + n * H : nullptr,
                                          c + n * H, y + (n * S + k) * H);
        if (S >= 2 && k + 2 < S) {
            const int64_t slot = S - 2 - k;
            for (int64_t n = 0; n < N; ++n) {
                if (!plain_[static_cast<size_t>(n)]) continue;
                const int64_t r = (l * N + n) * S + slot;
                std::copy(y + (n * S + k) * H, y + (n * S + k + 1) * H, win_h_.data() + r * H);
                std::copy(c + n * H, c + (n + 1) * H, win_c_.data() + r * H);
            }
        }
    }

    int64_t N_ = 1, S_ = 1, I0_ = 0, H_ = 0, G_ = 0, nls_ = 0;
    std::vector<Layer> layers_;
    PackedLinear head_;
    Tensor<float> bias_;  // [layer, G]: b_ih + b_hh
    Tensor<float> gx0_new_, gx0_ring_, gates_, rec_, y_, c_;
    // The windows in flight: h and c [layer, stream, slot e % S, H]; the finishing window's gathered h
    // [N, H], its h per layer [layer, N, H] and its c [N, H]; the plain order's head beside warm streams.
    Tensor<float> win_h_, win_c_, fin_in_, fin_y_, fin_c_, head_out_;
    // This step, per stream: steps past its first frame (warm: the windows in flight) / steps in the plain
    // order (its first frame, or every frame when S = 1).
    std::vector<uint8_t> warm_, plain_;
    bool any_warm_ = false, any_plain_ = false;
    const int64_t* frames_ = nullptr;  // the pipeline's frame counts, during a step
};

}  // namespace sparsepose::runtime
