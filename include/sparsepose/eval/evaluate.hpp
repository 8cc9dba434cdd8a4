#pragma once
// Evaluation of a model on the sequences of a prepared dataset, the way the tracker will run it
// (docs/design.md, "Evaluation protocol"; docs/metrics.md for every metric).
//
//   load_eval_sequences(dataset, "test")  -> the test sequences with their truth:
//       sparse [N, 54] raw signals (float), truth.rotations [N, 22, 3, 3] local (Gram-Schmidt of the stored
//       6D), truth.positions [N, 22, 3] world joints, head [N, 3] = the tracked head position (sparse[:, 0:3])
//   Predictor: sequence -> predicted local rotations [N, 22, 3, 3]; frame t may only use frames <= t.
//   SequenceModelPredictor<T>: the causal predictor of a trained sequence model (+ its frozen sparse
//       encoder): for frame t,
//         M*_t' = sparse encoder over frames t'-59..t' (start padded by repeating frame 0), every t'
//         x     = normalized X (Eq. 4-7) of frames t-S+1..t, padded the same way      [B, S, 54]
//         lat   = M*_t' of those frames                                              [B, S, D]
//         R_t   = Gram-Schmidt(SequenceModel(x, lat)[:, S - 1])  (zero LSTM state)  [B, 22, 3, 3]
//       batched over B frames, in eval mode (no dropout) under NoGradGuard.
//   evaluate(name, predictor, sequences, options) -> per-model result: the metrics over every frame
//       ("metrics") and over the frames with a full 60-frame history ("full_history"), and optionally the
//       predicted motion of every sequence. Predicted positions: FK of the predicted local rotations with
//       the dataset body, head-aligned (root placed so that the head joint sits at the tracked head).
#include <Eigen/Core>
#include <algorithm>
#include <cstdio>
#include <ostream>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "../body/forward_kinematics.hpp"
#include "../body/rotations.hpp"
#include "../body/skeleton.hpp"
#include "../core/error.hpp"
#include "../core/tape.hpp"
#include "../core/tensor.hpp"
#include "../data/causal_windows.hpp"
#include "../data/dataset.hpp"
#include "../data/sparse_signals.hpp"
#include "../model/motion_prior.hpp"
#include "../model/sequence_model.hpp"
#include "../model/sparse_encoder.hpp"
#include "geometric_features.hpp"
#include "kinetic_features.hpp"
#include "metrics.hpp"

namespace sparsepose::eval {

// One evaluation sequence: its raw sparse signals and its truth.
struct EvalSequence {
    std::string name;
    double fps = 30.0;
    Tensor<float> sparse;  // [N, 54] raw (un-normalized) sparse signals, paper layout
    MotionSequence truth;  // rotations [N, 22, 3, 3] local, positions [N, 22, 3] world
    Tensor<double> head;   // [N, 3] tracked head position
    int64_t frames() const { return truth.frames(); }
};

// The body of a prepared dataset (its index's "body"; neutral when absent), beta = 0.
inline body::Skeleton dataset_skeleton(const data::Dataset& ds) {
    return body::Skeleton::make(body::parse_body_model(ds.index().value("body", std::string("neutral"))));
}

// [N, 22 * 6] 6D (canonical columns) -> [N, 22, 3, 3] by Gram-Schmidt.
template <class T>
Tensor<double> rot6d_to_rotations(const T* x6, int64_t frames) {
    Tensor<double> r(Shape{frames, kNumJoints, 3, 3});
    double x[6];
    for (int64_t i = 0; i < frames * kNumJoints; ++i) {
        for (int k = 0; k < 6; ++k) x[k] = static_cast<double>(x6[i * 6 + k]);
        body::rot6d_to_matrix<double>(x, r.data() + i * 9, body::Rot6dLayout::columns);
    }
    return r;
}

inline EvalSequence make_eval_sequence(const data::SequenceData& s) {
    EvalSequence e;
    e.name = s.record.name;
    e.fps = s.record.fps > 0 ? s.record.fps : 30.0;
    const int64_t n = s.frames();
    const auto& sp = s.array("sparse");
    const auto& r6 = s.array("rot6d");
    const auto& jt = s.array("joints");
    if (static_cast<int64_t>(sp.size()) != n * data::kSparseDim || static_cast<int64_t>(r6.size()) != n * kNumJoints * 6 ||
        static_cast<int64_t>(jt.size()) != n * kNumJoints * 3)
        fail("eval: sequence '", e.name, "': array sizes do not match its ", n, " frames");
    e.sparse = Tensor<float>(Shape{n, data::kSparseDim});
    std::copy(sp.begin(), sp.end(), e.sparse.data());
    e.truth.rotations = rot6d_to_rotations(r6.data(), n);
    e.truth.positions = Tensor<double>(Shape{n, kNumJoints, 3});
    for (size_t i = 0; i < jt.size(); ++i) e.truth.positions[static_cast<int64_t>(i)] = jt[i];
    e.head = Tensor<double>(Shape{n, 3});
    const int hp = data::signal_offset(data::SignalLayout::paper, data::SignalKind::position);  // head xyz first
    for (int64_t t = 0; t < n; ++t)
        for (int k = 0; k < 3; ++k) e.head[t * 3 + k] = sp[static_cast<size_t>(t * data::kSparseDim + hp + k)];
    return e;
}

inline std::vector<EvalSequence> load_eval_sequences(const data::Dataset& ds, const std::string& split) {
    std::vector<EvalSequence> out;
    for (int64_t i : ds.indices(split)) out.push_back(make_eval_sequence(ds.view(i)));
    if (out.empty()) fail("eval: dataset ", ds.dir(), " has no '", split, "' sequences");
    return out;
}

// Predicted local rotations [N, 22, 3, 3] of one sequence.
using Predictor = std::function<Tensor<double>(const EvalSequence&)>;

// Head-aligned world positions of local rotations: FK with zero translation, then p - p[15] + head.
inline Tensor<double> head_aligned_positions(const Tensor<double>& local, const Tensor<double>& head,
                                             const body::Skeleton& skeleton) {
    const body::FkTensors<double> fk = body::forward_kinematics<double>(local, Tensor<double>(), skeleton);
    return head_aligned(fk.positions, head);
}

// The causal predictor of a trained sequence model (and, unless it is the No Motion Prior ablation, its
// frozen sparse encoder). The models are borrowed: they must outlive the predictor.
template <class T>
class SequenceModelPredictor {
public:
    SequenceModelPredictor(const model::SequenceModel<T>& seq, const model::SparseMotionEncoder<T>* sparse, int64_t window,
                           int64_t batch = 256)
        : seq_(&seq), sparse_(sparse), window_(window), batch_(batch) {
        if (seq.uses_motion_embedding() && sparse == nullptr)
            fail("eval: the sequence model uses motion embeddings but no sparse encoder was given");
        if (sparse != nullptr && seq.uses_motion_embedding() && sparse->d_model() != seq.latent_dim())
            fail("eval: the sparse encoder's d_model ", sparse->d_model(), " does not match the sequence model's latent size ",
                 seq.latent_dim());
        if (window < 1) fail("eval: sequence window must be >= 1, got ", window);
        if (batch < 1) fail("eval: batch must be >= 1, got ", batch);
    }

    // x6 raw output of the last step for every frame: [N, 132]
    Tensor<T> predict_6d(const Tensor<float>& sparse_raw) const {
        if (sparse_raw.rank() != 2 || sparse_raw.dim(1) != data::kSparseDim || sparse_raw.dim(0) < 1)
            fail("eval: sparse signals must be [N, 54] with N >= 1, got ", sparse_raw.shape().str());
        const int64_t n = sparse_raw.dim(0), S = window_, F = data::kSparseDim;
        Tensor<T> raw(Shape{n, F});
        for (int64_t i = 0; i < n * F; ++i) raw[i] = static_cast<T>(sparse_raw[i]);
        Tensor<T> latents;
        const bool emb = seq_->uses_motion_embedding();
        if (emb) latents = sparse_->sequence_latents(raw, batch_);  // [N, D]
        Tensor<T> x = raw.clone();
        data::normalize_global_positions(x, data::SignalLayout::paper);  // Eq. 4-7
        NoGradGuard no_grad;
        model::TrainingModeGuard<T> eval_mode(seq_->store(), false);
        Tensor<T> out(Shape{n, model::kPoseDim});
        for (int64_t first = 0; first < n; first += batch_) {
            const int64_t nb = std::min(batch_, n - first);
            const Tensor<T> xb = data::causal_windows(x, first, nb, S);                             // [nb, S, 54]
            const Tensor<T> lb = emb ? data::causal_windows(latents, first, nb, S) : Tensor<T>();  // [nb, S, D]
            Var<T> y = seq_->forward(Var<T>::constant(xb), emb ? Var<T>::constant(lb) : Var<T>());
            const Tensor<T>& yv = y.value();  // [nb, S, 132]
            for (int64_t b = 0; b < nb; ++b)
                std::copy(yv.data() + (b * S + S - 1) * model::kPoseDim, yv.data() + (b * S + S) * model::kPoseDim,
                          out.data() + (first + b) * model::kPoseDim);
        }
        return out;
    }

    Tensor<double> operator()(const EvalSequence& s) const {
        const Tensor<T> x6 = predict_6d(s.sparse);
        return rot6d_to_rotations(x6.data(), x6.dim(0));
    }

private:
    const model::SequenceModel<T>* seq_;
    const model::SparseMotionEncoder<T>* sparse_;
    int64_t window_, batch_;
};

// A batch motion encoder for Motion Distance / FID from a prior's full motion encoder (borrowed):
// windows [B, W, 22, 3, 3] -> latents [B, D], `batch` windows per forward pass, eval mode, no recording.
template <class T>
BatchMotionEncoder prior_batch_encoder(const model::MotionPrior<T>& prior, int64_t batch = 256) {
    auto f = [&prior, batch](const Tensor<double>& w6) -> RowMatrix<double> {  // [B, W, 132]
        NoGradGuard no_grad;
        model::TrainingModeGuard<T> eval_mode(prior.store(), false);
        const int64_t B = w6.dim(0), W = w6.dim(1), C = w6.dim(2);
        RowMatrix<double> z(B, prior.d_model());
        for (int64_t first = 0; first < B; first += batch) {
            const int64_t nb = std::min(batch, B - first);
            Tensor<T> x(Shape{nb, W, C});
            for (int64_t i = 0; i < nb * W * C; ++i) x[i] = static_cast<T>(w6[first * W * C + i]);
            Var<T> m = prior.encode(Var<T>::constant(x));
            for (int64_t b = 0; b < nb; ++b)
                for (int64_t d = 0; d < prior.d_model(); ++d) z(first + b, d) = static_cast<double>(m.value()[b * prior.d_model() + d]);
        }
        return z;
    };
    return rot6d_batch_encoder(f, body::Rot6dLayout::columns);
}

struct EvalOptions {
    MetricsOptions metrics;              // fps is taken from each sequence
    int full_history = kMotionWindow;    // frames of history of the "full_history" column (60; --min-history)
    Averaging averaging = Averaging::frames;  // --average per-frame | per-sequence
    // FID_k / Div_k (kinetic_features.hpp) and FID_g / Div_g (geometric_features.hpp): the kMotionWindow-frame
    // windows ending at frames t >= 59 with t % feature_stride == 0, of the head-aligned predicted and the
    // true world positions; 0 = off.
    int feature_stride = 1;
    bool keep_predictions = false;       // keep every sequence's predicted motion in the result
    // Called after each sequence (done, total, name); may be empty.
    std::function<void(size_t, size_t, const std::string&)> progress;
};

struct SequencePrediction {
    std::string name;
    MotionSequence pred;  // local rotations, head-aligned world positions
};

struct ModelResult {
    std::string name;
    MetricsReport all;           // every frame
    MetricsReport full_history;  // frames with a full history (EvalOptions::full_history frames)
    FeatureDistribution kinetic;    // FID_k and Div_k over the 60-frame windows
    FeatureDistribution geometric;  // FID_g and Div_g over the same windows
    std::vector<SequencePrediction> predictions;  // when keep_predictions
};

inline ModelResult evaluate(const std::string& name, const Predictor& predictor, const std::vector<EvalSequence>& seqs,
                            const body::Skeleton& skeleton, const EvalOptions& options = {}) {
    if (!predictor) fail("eval: model '", name, "' has no predictor");
    if (seqs.empty()) fail("eval: model '", name, "': no sequences to evaluate");
    if (options.full_history < 1) fail("eval: the full-history length must be >= 1 frame, got ", options.full_history);
    if (options.feature_stride < 0) fail("eval: feature_stride must be >= 0, got ", options.feature_stride);
    MetricsAccumulator all(options.averaging), full(options.averaging);
    std::vector<Eigen::VectorXd> kin_pred, kin_true, geo_pred, geo_true;
    ModelResult r;
    r.name = name;
    for (size_t i = 0; i < seqs.size(); ++i) {
        const EvalSequence& s = seqs[i];
        MotionSequence pred;
        pred.rotations = predictor(s);
        if (!pred.rotations.defined() || pred.rotations.rank() != 4 || pred.rotations.dim(0) != s.frames())
            fail("eval: model '", name, "' predicted ",
                 pred.rotations.defined() ? pred.rotations.shape().str() : std::string("nothing"), " for sequence '", s.name,
                 "' of ", s.frames(), " frames (need [", s.frames(), ", 22, 3, 3])");
        pred.positions = head_aligned_positions(pred.rotations, s.head, skeleton);
        MetricsOptions mo = options.metrics;
        mo.fps = s.fps;
        FrameMetrics fm;
        try {
            fm = compute_frame_metrics(pred, s.truth, s.head, mo);
        } catch (const Error& e) {
            fail("eval: model '", name, "', sequence '", s.name, "': ", e.what());
        }
        all.add(fm);
        full.add(fm, full_history_mask(s.frames(), options.full_history));
        if (options.feature_stride > 0) {
            const int64_t W = kMotionWindow, frame = kNumJoints * 3;
            for (int64_t t = W - 1; t < s.frames(); ++t)
                if (t % options.feature_stride == 0) {
                    const double* p = pred.positions.data() + (t - W + 1) * frame;
                    const double* q = s.truth.positions.data() + (t - W + 1) * frame;
                    kin_pred.push_back(kinetic_features(p, W, s.fps));
                    kin_true.push_back(kinetic_features(q, W, s.fps));
                    geo_pred.push_back(geometric_features(p, W, s.fps));
                    geo_true.push_back(geometric_features(q, W, s.fps));
                }
        }
        if (options.keep_predictions) r.predictions.push_back({s.name, std::move(pred)});
        if (options.progress) options.progress(i + 1, seqs.size(), s.name);
    }
    r.all = all.report();
    r.full_history = full.report();
    r.kinetic = feature_distribution(kin_pred, kin_true);
    r.geometric = feature_distribution(geo_pred, geo_true);
    return r;
}

// One line per model: FID_k and Div_k over the 60-frame windows (and the true motion's Div_k), then the same
// of FID_g and Div_g.
inline void print_feature_distributions(std::ostream& os, const std::vector<ModelResult>& results) {
    auto num = [](const std::optional<double>& v, int prec) {
        if (!v) return std::string("n/a");
        char b[32];
        std::snprintf(b, sizeof b, "%.*f", prec, *v);
        return std::string(b);
    };
    os << "Kinetic features (no network; docs/metrics.md): FID_k, Div_k (predicted / true), 60-frame windows\n";
    for (const auto& r : results)
        os << "  " << r.name << ": FID_k " << num(r.kinetic.fid, 3) << ", Div_k " << num(r.kinetic.diversity, 3) << " / "
           << num(r.kinetic.diversity_true, 3) << " (" << r.kinetic.windows << " windows)\n";
    os << "Geometric features (no network; docs/metrics.md): FID_g, Div_g (predicted / true), the same windows\n";
    for (const auto& r : results)
        os << "  " << r.name << ": FID_g " << num(r.geometric.fid, 3) << ", Div_g " << num(r.geometric.diversity, 3)
           << " / " << num(r.geometric.diversity_true, 3) << " (" << r.geometric.windows << " windows)\n";
}

}  // namespace sparsepose::eval
