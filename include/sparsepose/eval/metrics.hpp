#pragma once
// The evaluation metrics of one model over a test set (docs/metrics.md has every definition).
//
// Two steps, so that one pass over a sequence feeds several columns:
//   1. compute_frame_metrics(pred, truth, head, options): per-frame sums and counts of every metric for
//      one sequence (and the motion-encoder latents of its windows), in the reported units;
//   2. MetricsAccumulator::add(frame_metrics, mask): adds the frames whose mask entry is non-zero. One
//      accumulator per column (all frames; frames with a full 60-frame history, full_history_mask()),
//      over all test sequences; report() finalizes sum / count into a MetricsReport.
//
//   pred.rotations, truth.rotations: [N, 22, 3, 3]   pred.positions, truth.positions: [N, 22, 3]
//   head: [N, 3] the tracked head position (head_track(truth.positions) when it is the head joint)
//
// Position frames: "pelvis-relative" = p - p[:, 0] (the paper's MPJPE and Legs MPJPE); "head-aligned" =
// p_hat - p_hat[:, 15] + head for the prediction and the world positions for the truth (AvatarPoser /
// AGRoL MPJPE = the paper's Global MPJPE, and hand / upper / lower / root PE, jitter, foot sliding).
#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <optional>
#include <vector>

#include "../core/error.hpp"
#include "../core/tensor.hpp"
#include "fid.hpp"
#include "foot_sliding.hpp"
#include "joint_sets.hpp"
#include "motion_distance.hpp"
#include "per_joint.hpp"
#include "report.hpp"
#include "sequence.hpp"

namespace sparsepose::eval {

enum class PositionFrame { pelvis_relative, head_aligned };

struct MetricsOptions {
    double fps = 30.0;                                   // frame rate of the sequences (velocities, jerk)
    LegsJointSet legs = LegsJointSet::knees_ankles;       // paper_code: the paper code's {4, 5, 6, 7}
    BodySplit body_split = BodySplit::agrol;             // upper / lower PE sets
    MpjreDefinition mpjre = MpjreDefinition::geodesic;   // agrol_axis_angle, geodesic_capped90
    PositionFrame mpjve_frame = PositionFrame::pelvis_relative;  // the paper's code; head_aligned: AGRoL's
    PositionFrame jitter_frame = PositionFrame::head_aligned;    // AGRoL's
    // Motion Distance and FID: the second motion encoder (either one; batch wins when both are set).
    // Without one, both metrics are not available.
    MotionEncoder encoder;
    BatchMotionEncoder batch_encoder;
    int motion_window = kMotionWindow;  // frames per window (60)
    int motion_stride = 1;              // encode the windows ending at frames t with t % stride == 0
    FootSlidingOptions foot;
};

inline void check_metrics_options(const MetricsOptions& o) {
    if (!(o.fps > 0.0) || !std::isfinite(o.fps)) fail("MetricsOptions: fps must be positive and finite, got ", o.fps);
    if (o.motion_window < 1) fail("MetricsOptions: motion_window must be >= 1, got ", o.motion_window);
    if (o.motion_stride < 1) fail("MetricsOptions: motion_stride must be >= 1, got ", o.motion_stride);
    check_foot_sliding_options(o.foot);
}

// Per-frame sums and counts of one sequence. sums[Metric::fid] stays empty: the FID is distributional,
// fed by the latents.
struct FrameMetrics {
    int64_t frames = 0;
    std::array<FrameSums, kNumMetrics> sums;
    FrameSums jitter_gt;
    FrameSums foot_sliding_gt;
    std::vector<int64_t> window_ends;           // frames whose window was encoded
    std::vector<Eigen::VectorXd> pred_latents;  // one per window_ends entry
    std::vector<Eigen::VectorXd> true_latents;

    FrameSums& operator[](Metric m) { return sums[static_cast<size_t>(m)]; }
    const FrameSums& operator[](Metric m) const { return sums[static_cast<size_t>(m)]; }
};

inline FrameMetrics compute_frame_metrics(const MotionSequence& pred, const MotionSequence& truth, const Tensor<double>& head,
                                          const MetricsOptions& options = {}) {
    check_metrics_options(options);
    validate_pair(pred, truth, head);
    const int64_t n = truth.frames();

    const Tensor<double> pred_rel = pelvis_relative(pred.positions);
    const Tensor<double> true_rel = pelvis_relative(truth.positions);
    const Tensor<double> pred_glob = head_aligned(pred.positions, head);
    const Tensor<double>& true_glob = truth.positions;

    FrameMetrics fm;
    fm.frames = n;
    fm[Metric::mpjpe] = position_error_sums(pred_rel, true_rel, all_joints());
    fm[Metric::legs_mpjpe] = position_error_sums(pred_rel, true_rel, legs_joints(options.legs));
    fm[Metric::global_mpjpe] = position_error_sums(pred_glob, true_glob, all_joints());
    const bool vel_rel = options.mpjve_frame == PositionFrame::pelvis_relative;
    fm[Metric::mpjve] = velocity_error_sums(vel_rel ? pred_rel : pred_glob, vel_rel ? true_rel : true_glob, all_joints(), options.fps);
    fm[Metric::mpjre] = rotation_error_sums(pred.rotations, truth.rotations, options.mpjre);
    const bool jit_rel = options.jitter_frame == PositionFrame::pelvis_relative;
    fm[Metric::jitter] = jerk_sums(jit_rel ? pred_rel : pred_glob, all_joints(), options.fps);
    fm.jitter_gt = jerk_sums(jit_rel ? true_rel : true_glob, all_joints(), options.fps);
    fm[Metric::hand_pe] = position_error_sums(pred_glob, true_glob, hand_joints());
    fm[Metric::upper_pe] = position_error_sums(pred_glob, true_glob, upper_body_joints(options.body_split));
    fm[Metric::lower_pe] = position_error_sums(pred_glob, true_glob, lower_body_joints(options.body_split));
    fm[Metric::root_pe] = position_error_sums(pred_glob, true_glob, root_joints());
    fm[Metric::foot_sliding] = foot_sliding_sums(pred_glob, true_glob, options.foot);
    fm.foot_sliding_gt = foot_sliding_sums(true_glob, true_glob, options.foot);

    FrameSums md(n);
    if (options.encoder || options.batch_encoder) {
        for (int64_t t = 0; t < n; t += options.motion_stride) fm.window_ends.push_back(t);
        fm.pred_latents = encode_windows(pred.rotations, fm.window_ends, options.motion_window, options.encoder, options.batch_encoder);
        fm.true_latents = encode_windows(truth.rotations, fm.window_ends, options.motion_window, options.encoder, options.batch_encoder);
        if (fm.pred_latents[0].size() != fm.true_latents[0].size())
            fail("compute_frame_metrics: the encoder's latents of predicted and true windows have sizes ",
                 fm.pred_latents[0].size(), " and ", fm.true_latents[0].size());
        for (size_t i = 0; i < fm.window_ends.size(); ++i) {
            size_t t = static_cast<size_t>(fm.window_ends[i]);
            md.sum[t] = cosine_distance(fm.pred_latents[i], fm.true_latents[i]);
            md.count[t] = 1.0;
        }
    }
    fm[Metric::motion_distance] = md;
    return fm;
}

// 1 for frames t >= window - 1 (frames t-59..t all exist: a full 60-frame history), else 0.
inline std::vector<uint8_t> full_history_mask(int64_t frames, int window = kMotionWindow) {
    if (frames < 0 || window < 1) fail("full_history_mask: frames ", frames, ", window ", window);
    std::vector<uint8_t> m(static_cast<size_t>(frames), 0);
    for (int64_t t = window - 1; t < frames; ++t) m[static_cast<size_t>(t)] = 1;
    return m;
}

enum class Averaging {
    frames,     // every counted frame of every sequence weighs the same (the default; docs/design.md)
    sequences,  // mean per sequence, then mean over sequences (AvatarPoser / AGRoL / the paper's code)
};

class MetricsAccumulator {
public:
    explicit MetricsAccumulator(Averaging averaging = Averaging::frames) : averaging_(averaging) {}

    // Adds the frames t with mask[t] != 0 (an empty mask = every frame).
    void add(const FrameMetrics& fm, const std::vector<uint8_t>& mask = {}) {
        if (!mask.empty() && static_cast<int64_t>(mask.size()) != fm.frames)
            fail("MetricsAccumulator::add: mask has ", mask.size(), " entries for a sequence of ", fm.frames, " frames");
        auto on = [&](int64_t t) { return mask.empty() || mask[static_cast<size_t>(t)] != 0; };
        int64_t counted = 0;
        for (int64_t t = 0; t < fm.frames; ++t) counted += on(t) ? 1 : 0;
        frames_ += counted;
        for (int i = 0; i < kNumMetrics; ++i)
            if (static_cast<Metric>(i) != Metric::fid) means_[static_cast<size_t>(i)].add(fm.sums[static_cast<size_t>(i)], on);
        jitter_gt_.add(fm.jitter_gt, on);
        foot_sliding_gt_.add(fm.foot_sliding_gt, on);
        if (fm.pred_latents.size() != fm.window_ends.size() || fm.true_latents.size() != fm.window_ends.size())
            fail("MetricsAccumulator::add: ", fm.window_ends.size(), " windows but ", fm.pred_latents.size(), " predicted and ",
                 fm.true_latents.size(), " true latents");
        for (size_t i = 0; i < fm.window_ends.size(); ++i)
            if (on(fm.window_ends[i])) {
                fid_pred_.add(fm.pred_latents[i]);
                fid_true_.add(fm.true_latents[i]);
            }
    }

    // Adds another accumulator's frames (same averaging).
    void merge(const MetricsAccumulator& o) {
        if (o.averaging_ != averaging_) fail("MetricsAccumulator::merge: the two accumulators average differently");
        frames_ += o.frames_;
        for (size_t i = 0; i < means_.size(); ++i) means_[i].merge(o.means_[i]);
        jitter_gt_.merge(o.jitter_gt_);
        foot_sliding_gt_.merge(o.foot_sliding_gt_);
        fid_pred_.merge(o.fid_pred_);
        fid_true_.merge(o.fid_true_);
    }

    int64_t frames() const { return frames_; }
    int64_t fid_samples() const { return fid_pred_.count(); }

    MetricsReport report() const {
        MetricsReport r;
        r.frames = frames_;
        for (int i = 0; i < kNumMetrics; ++i) r.values[static_cast<size_t>(i)] = means_[static_cast<size_t>(i)].value(averaging_);
        r[Metric::fid] = fid(fid_pred_, fid_true_);
        r.jitter_gt = jitter_gt_.value(averaging_);
        r.foot_sliding_gt_cm = foot_sliding_gt_.value(averaging_);
        return r;
    }

private:
    struct Mean {
        double sum = 0.0, count = 0.0;  // over frames
        double seq_sum = 0.0;           // sum of per-sequence means
        int64_t seqs = 0;               // sequences with at least one term
        template <class On>
        void add(const FrameSums& fs, On on) {
            double s = 0.0, c = 0.0;
            for (int64_t t = 0; t < fs.frames(); ++t)
                if (on(t)) {
                    s += fs.sum[static_cast<size_t>(t)];
                    c += fs.count[static_cast<size_t>(t)];
                }
            sum += s;
            count += c;
            if (c > 0.0) {
                seq_sum += s / c;
                ++seqs;
            }
        }
        void merge(const Mean& o) {
            sum += o.sum;
            count += o.count;
            seq_sum += o.seq_sum;
            seqs += o.seqs;
        }
        std::optional<double> value(Averaging a) const {
            if (a == Averaging::frames) return count > 0.0 ? std::optional<double>(sum / count) : std::nullopt;
            return seqs > 0 ? std::optional<double>(seq_sum / static_cast<double>(seqs)) : std::nullopt;
        }
    };

    Averaging averaging_;
    int64_t frames_ = 0;
    std::array<Mean, kNumMetrics> means_{};
    Mean jitter_gt_, foot_sliding_gt_;
    GaussianStats fid_pred_, fid_true_;
};

}  // namespace sparsepose::eval
