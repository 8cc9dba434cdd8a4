#pragma once
// runtime::Tracker: the per-frame API of the library (docs/tracker.md). Once per frame the caller pushes a
// timestamp and the headset and controller poses; the tracker returns the full body in the caller's frame.
//
//   runtime::TrackerOptions opt;                         // frame, device offsets, calibration, limits
//   opt.frame = runtime::Frame::openxr;
//   opt.offsets = runtime::DeviceOffsets::vr_estimates();
//   runtime::Tracker tracker("model.safetensors", opt);  // a `sparsepose export` file
//   const runtime::BodyPose& pose = tracker.push(t, head, left, right);
//   if (pose.valid) use(pose.global_positions[15]);
//
// Per push (t in seconds, strictly increasing):
//   1. each device pose is checked (tracked flag, NaN / inf, unit quaternion within
//      limits.quaternion_tolerance: small deviations are normalized; a matrix orthonormal within
//      limits.matrix_tolerance; a jump of more than limits.max_jump_m from the last good pose), mapped to the
//      internal frame (coordinates.hpp), the floor subtracted and the device-to-joint offset applied
//      (calibration.hpp). A rejected device is held: its last good world pose for up to limits.hold_seconds,
//      then (hands only) held rigidly relative to the head, so a lost hand follows the body. A hand never
//      seen yet is placed at the rest skeleton's hand relative to the head. Until the head has been seen
//      once, no pose is produced (valid = false).
//   2. resampling to the model's 30 fps: ticks at t0 + k / 30 (t0 = the first push); every tick in
//      (t_prev, t] runs one model frame on the poses interpolated between the two pushes that bracket it
//      (positions linearly, rotations by slerp). A push before the next tick runs nothing and returns the
//      last pose; a gap longer than limits.max_gap_seconds restarts the tick clock at t (one tick, no
//      interpolation across the gap). Time that is not finite, repeated or going backwards is rejected
//      (time_rejected) and changes nothing.
//   3. each model frame: X_t (data/sparse_signals.hpp, positions divided by the user scale) into the
//      StreamingPipeline (runtime/pipeline.hpp: sparse encoder + embedding + sequence model, eval's causal
//      predictor, cold start padded by repeating the first frame).
//   4. the newest frame's 6D -> local rotations (Gram-Schmidt, as eval), FK of the scaled rest skeleton,
//      the root placed so the head joint sits at the tracked head (as eval's head alignment), the floor
//      added back and everything mapped to the caller's frame.
//
// Steady state (after the first model frame) allocates nothing; results are deterministic.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/SVD>

#include "../body/forward_kinematics.hpp"
#include "../body/rotations.hpp"
#include "../body/skeleton.hpp"
#include "../core/error.hpp"
#include "../data/sparse_signals.hpp"
#include "calibration.hpp"
#include "coordinates.hpp"
#include "model_bundle.hpp"
#include "pipeline.hpp"
#include "tracker_warnings.hpp"

namespace sparsepose::runtime {

inline constexpr double kModelFps = 30.0;
inline constexpr const char* kCalibrationDeviceNames[3] = {"headset", "left controller", "right controller"};
inline constexpr int kPoseJoints = body::kNumJoints;  // 22

enum class RotationInput { quaternion = 0, matrix = 1 };

// One device sample in the caller's frame.
struct DevicePose {
    double position[3] = {0, 0, 0};
    double quaternion[4] = {0, 0, 0, 1};                // [x, y, z, w], used when rotation == quaternion
    double matrix[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};     // row-major, used when rotation == matrix
    RotationInput rotation = RotationInput::quaternion;
    bool tracked = true;

    static DevicePose from_quaternion(const double* p, const double* xyzw, bool tracked = true) {
        DevicePose d;
        std::copy(p, p + 3, d.position);
        std::copy(xyzw, xyzw + 4, d.quaternion);
        d.tracked = tracked;
        return d;
    }
    static DevicePose from_matrix(const double* p, const double* R, bool tracked = true) {
        DevicePose d;
        std::copy(p, p + 3, d.position);
        std::copy(R, R + 9, d.matrix);
        d.rotation = RotationInput::matrix;
        d.tracked = tracked;
        return d;
    }
};

// One timestamped sample of the three devices (recordings: runtime/device_recording.hpp; calibration).
struct DeviceSample {
    double t = 0;
    DevicePose device[3];  // head, left, right
};

// What became of one device's sample in a push.
enum class InputStatus : uint8_t {
    used = 0,           // the sample was good and used
    held = 1,           // rejected (see reasons): the last good world pose was used
    held_relative = 2,  // rejected for longer than hold_seconds: the last good pose relative to the head
    default_pose = 3,   // no good sample yet (hands): the rest skeleton's hand relative to the head
    missing = 4,        // no good head sample yet: no pose produced
};
inline const char* input_status_name(InputStatus s) {
    switch (s) {
        case InputStatus::used: return "used";
        case InputStatus::held: return "held";
        case InputStatus::held_relative: return "held_relative";
        case InputStatus::default_pose: return "default_pose";
        case InputStatus::missing: return "missing";
    }
    return "?";
}
// Why a sample was rejected (bit flags).
enum InputReason : uint32_t {
    kReasonNone = 0,
    kReasonNotTracked = 1u << 0,   // tracked == false
    kReasonNonFinite = 1u << 1,    // NaN / inf in position or rotation
    kReasonBadRotation = 1u << 2,  // quaternion norm off by more than the tolerance, or a matrix that is not a rotation
    kReasonJump = 1u << 3,         // moved more than max_jump_m since the last good sample
};

struct InputReport {
    InputStatus status = InputStatus::missing;
    uint32_t reasons = kReasonNone;  // InputReason bits (0 when used)
};

// Push times beyond +-kDeviceMaxTime seconds are rejected (time_rejected), as the device CSV reader refuses
// them: at 1e10 a double still resolves microseconds, beyond it the 30 fps ticks round away (a push at
// 1e300 would otherwise never reach its next tick). limits.max_gap_seconds is at most kMaxGapSeconds: one
// push runs up to 30 ticks per second of gap, so this bounds a push at 300 model frames.
inline constexpr double kDeviceMaxTime = 1e10;  // seconds (Unix seconds reach it in the year 2286)
inline constexpr double kMaxGapSeconds = 10.0;

struct TrackingLimits {
    double quaternion_tolerance = 0.05;  // | |q| - 1 | beyond this rejects; below it q is normalized
    double matrix_tolerance = 1e-3;      // max |R^T R - I| beyond this (or det <= 0) rejects
    double max_jump_m = 0.5;             // per 1/30 s: a sample dt after the last good one may move max_jump_m * 30 dt
                                         // (15 m/s by default; checked only while that sample is recent)
    double hold_seconds = 0.5;           // world hold, then hands follow the head
    double max_gap_seconds = 0.5;        // a longer gap between pushes restarts the 30 fps clock
    double min_push_rate_hz = 10.0;      // pushes further apart than 1 / this (and not a gap) raise kWarningLowPushRate
};

struct TrackerOptions {
    Frame frame = Frame::internal;
    DeviceOffsets offsets = DeviceOffsets::none();
    Calibration calibration;
    TrackingLimits limits;
    // The model's weights for the products: fp32, or bf16 (AVX512_BF16 CPUs; runtime/pipeline.hpp,
    // docs/tracker.md for its measured accuracy). A CPU without the instructions is a clear error here.
    kernels::Precision precision = kernels::Precision::fp32;
};

// The body of the newest 30 fps tick, in the caller's frame. Joint order: SMPL (body::joint_name).
struct BodyPose {
    double local_quaternions[kPoseJoints][4];  // [x, y, z, w]; joint 0 = root orientation (world)
    double local_rotations[kPoseJoints][9];    // row-major; child frame relative to the parent's
    double global_rotations[kPoseJoints][9];   // world orientation of each joint
    double global_quaternions[kPoseJoints][4];
    double global_positions[kPoseJoints][3];   // meters
    double root_translation[3];                // the pelvis' world position (= global_positions[0])
    double time = 0;                           // seconds: the tick this pose belongs to
    bool valid = false;                        // a pose has been produced (the head was seen)
    bool cold_start = true;                    // fewer model frames than the model's windows so far
    bool time_rejected = false;                // this push's timestamp was rejected (nothing changed)
    bool gap_restart = false;                  // this push restarted the 30 fps clock after a long gap
    int model_frames_run = 0;                  // model frames run by this push (0, 1 or more)
    int64_t frames_seen = 0;                   // model frames since the start / reset()
    uint32_t warnings = 0;                     // TrackerWarning bits of this push (tracker_warning_text)
    InputReport inputs[3];                     // head, left hand, right hand
};

class Tracker {
public:
    Tracker(const std::string& model_path, const TrackerOptions& options = {})
        : Tracker(load_model_bundle(model_path), options) {}
    Tracker(const Tracker&) = delete;  // the pipeline refers to the bundle member
    Tracker& operator=(const Tracker&) = delete;
    Tracker(const ModelBundle& bundle, const TrackerOptions& options = {}) : Tracker(bundle, options, nullptr, 0) {}
    Tracker(Tracker&&) = delete;

private:
    friend class TrackerBatch;
    // shared == null: the tracker owns a single-stream pipeline. Else it is stream `stream` of a shared
    // N-stream pipeline (TrackerBatch, tracker_batch.hpp), which steps it.
    Tracker(const ModelBundle& bundle, const TrackerOptions& options, StreamingPipeline* shared, int64_t stream)
        : bundle_(bundle), options_(options), map_(options.frame), stream_(stream) {
        if (shared) {
            pipeline_ = shared;
        } else {
            own_pipeline_ = std::make_unique<StreamingPipeline>(bundle_, 1, options.precision);
            pipeline_ = own_pipeline_.get();
        }
        pending_.reserve(static_cast<size_t>(kMaxGapSeconds * kModelFps) + 4);
        const TrackingLimits& L = options.limits;
        auto check = [](const char* name, double v, bool allow_zero) {
            if (!std::isfinite(v) || v < 0 || (!allow_zero && v == 0))
                fail("Tracker: limits.", name, " must be ", allow_zero ? "finite and >= 0" : "positive", ", got ", v);
        };
        check("quaternion_tolerance", L.quaternion_tolerance, true);
        check("matrix_tolerance", L.matrix_tolerance, true);
        check("max_jump_m", L.max_jump_m, false);
        check("hold_seconds", L.hold_seconds, true);
        check("max_gap_seconds", L.max_gap_seconds, false);
        if (L.max_gap_seconds > kMaxGapSeconds)
            fail("Tracker: limits.max_gap_seconds must be at most ", kMaxGapSeconds, " s (a push runs 30 model frames per "
                 "second of gap), got ", L.max_gap_seconds);
        check("min_push_rate_hz", L.min_push_rate_hz, false);
        for (int k = 0; k < 3; ++k) {
            const DeviceOffset& o = options.offsets[k];
            for (double v : o.translation)
                if (!std::isfinite(v)) fail("Tracker: offsets[", k, "].translation is not finite");
            const double n = std::sqrt(o.rotation_xyzw[0] * o.rotation_xyzw[0] + o.rotation_xyzw[1] * o.rotation_xyzw[1] +
                                       o.rotation_xyzw[2] * o.rotation_xyzw[2] + o.rotation_xyzw[3] * o.rotation_xyzw[3]);
            if (!(std::fabs(n - 1) <= 1e-3)) fail("Tracker: offsets[", k, "].rotation_xyzw is not a unit quaternion (norm ", n, ")");
            offset_[k].p = body::Vec3<double>(o.translation[0], o.translation[1], o.translation[2]);
            offset_[k].R = xyzw_to_matrix(o.rotation_xyzw);
        }
        scale_ = options.calibration.scale(bundle_.skeleton);
        rest_ = scaled_rest_joints(bundle_.skeleton, scale_);
        window_ = std::max<int64_t>(bundle_.sequence_window(), bundle_.encoder_window());
        reset();
    }

public:
    // Starts over: forgets every sample, the clock and the model's history.
    void reset() {
        pipeline_->reset_stream(stream_);
        pose_ = BodyPose{};
        have_sample_ = false;
        have_prev_frame_ = false;
        frames_seen_ = 0;
        below_floor_since_ = tilted_since_ = jump_second_start_ = -1;
        jump_second_pushes_ = jump_second_rejected_ = 0;
        head_jumping_ = false;
        for (auto& d : dev_) d = DeviceState{};
        init_pose_identity();
    }

    const BodyPose& push(double t, const DevicePose& head, const DevicePose& left, const DevicePose& right) {
        if (!own_pipeline_)
            fail("Tracker::push: this tracker is stream ", stream_, " of a TrackerBatch; push through TrackerBatch::push");
        const int64_t ticks = begin_push(t, head, left, right);
        for (int64_t i = 0; i < ticks; ++i) {
            tick_input(i, x32_);
            tick_output(i, pipeline_->step(x32_));
        }
        finish_push();
        return pose_;
    }

private:
    // A push in three phases, so that TrackerBatch can run the model frames of many trackers in one step:
    //   begin_push   checks the time and the devices, and lists the 30 fps ticks this push runs (with the
    //                device poses interpolated at each), without running the model;
    //   tick_input   X_t of tick i (54 values), in tick order;  tick_output  the model's 132 outputs of tick i;
    //   finish_push  the pose of the newest tick.
    struct PendingTick {
        double tau = 0;
        RigidPose at[3];
    };

    int64_t begin_push(double t, const DevicePose& head, const DevicePose& left, const DevicePose& right) {
        pending_.clear();
        pose_.model_frames_run = 0;
        pose_.time_rejected = false;
        pose_.gap_restart = false;
        pose_.warnings = kWarningNone;
        if (!std::isfinite(t) || std::fabs(t) > kDeviceMaxTime || (have_sample_ && !(t > t_prev_))) {
            pose_.time_rejected = true;
            return 0;
        }
        const DevicePose* in[3] = {&head, &left, &right};
        RigidPose cur[3];
        if (!resolve(0, *in[0], t, nullptr, cur[0], pose_.inputs[0])) {
            for (int k = 1; k < 3; ++k) pose_.inputs[k] = InputReport{InputStatus::missing, kReasonNone};
            return 0;  // no head yet: nothing to anchor the body to
        }
        for (int k = 1; k < 3; ++k) resolve(k, *in[k], t, &cur[0], cur[k], pose_.inputs[k]);
        check_plausibility(t, cur[0]);

        if (!have_sample_ || t - t_prev_ > options_.limits.max_gap_seconds) {
            if (have_sample_) {
                pose_.gap_restart = true;
                have_prev_frame_ = false;  // no velocity across the gap: X_t as at a first frame
            }
            have_sample_ = true;
            t0_ = t;
            tick_ = 0;
            t_prev_ = t;
            for (int k = 0; k < 3; ++k) prev_[k] = cur[k];
        }
        for (;;) {
            const double tau = t0_ + static_cast<double>(tick_) / kModelFps;
            if (tau > t + kTickSlack) break;
            const double a = t > t_prev_ ? std::clamp((tau - t_prev_) / (t - t_prev_), 0.0, 1.0) : 1.0;
            pending_.emplace_back();  // within the reserved capacity: t - t_prev_ <= max_gap_seconds
            PendingTick& pt = pending_.back();
            pt.tau = tau;
            for (int k = 0; k < 3; ++k) interpolate(prev_[k], cur[k], a, pt.at[k]);
            ++tick_;
        }
        for (int k = 0; k < 3; ++k) prev_[k] = cur[k];
        t_prev_ = t;
        return static_cast<int64_t>(pending_.size());
    }

    // X_t of pending tick i (the model sees the mean body: positions divided by the user scale).
    void tick_input(int64_t i, float* x54) {
        const PendingTick& pt = pending_[static_cast<size_t>(i)];
        data::TrackedFrame<double> f;
        for (int k = 0; k < 3; ++k) {
            for (int a = 0; a < 3; ++a) f.position[k][a] = pt.at[k].p[a] / scale_;
            Eigen::Map<body::Mat3<double>>(f.rotation[k]) = pt.at[k].R;
        }
        double x[data::kSparseSignalSize];
        data::sparse_signal_frame<double>(f, have_prev_frame_ ? &prev_frame_ : nullptr, data::SignalLayout::paper, x);
        for (int a = 0; a < data::kSparseSignalSize; ++a) x54[a] = static_cast<float>(x[a]);
        prev_frame_ = f;
        have_prev_frame_ = true;
    }

    // The model's raw 6D output y [132] of pending tick i.
    void tick_output(int64_t i, const float* y) {
        const PendingTick& pt = pending_[static_cast<size_t>(i)];
        std::copy(y, y + 6 * kPoseJoints, raw6d_);
        ++frames_seen_;
        pose_.time = pt.tau;
        ++pose_.model_frames_run;
        if (on_tick_) {  // every tick's pose, not only the newest (recorders: `sparsepose track`)
            finish_pose(pt.at[0].p);
            on_tick_(pose_);
        }
    }

    void finish_push() {
        if (!pending_.empty() && !on_tick_) finish_pose(pending_.back().at[0].p);
    }

public:

    // Estimates the floor height, the user height and the controllers' rotation offsets from samples of the user
    // standing still in the calibration pose (calibration.hpp, docs/tracker.md), applies them (options().calibration,
    // options().offsets) and resets the tracker. The samples are in the tracker's frame; the head offset and the
    // controllers' translation offsets are the configured ones. Errors (nothing changed) when the samples span less
    // than o.min_seconds, a device is untracked or not finite, the user moves, or the pose is not the calibration pose.
    //   floor unknown: head joint height above the floor h = s a, wrist height w = s b (a, b: the rest skeleton in
    //     the calibration pose) -> s = (h - w) / (a - b), floor = head_y - s a;  floor known: s = (head_y - floor) / a.
    //   user_height = s model_height;  R_offset(hand) = R_controller^T H W_hand (H: the head's heading, W: the
    //     wrist rotation of the calibration pose), all from the mean poses over the samples.
    CalibrationResult calibrate(const std::vector<DeviceSample>& samples, const CalibrationOptions& o = {}) {
        const size_t n = samples.size();
        if (n < 2) fail("calibrate: ", n, " samples; need a few seconds of the user standing in the calibration pose");
        const double span = samples.back().t - samples.front().t;
        if (!(span >= o.min_seconds))
            fail("calibrate: the samples span ", span, " s; need at least ", o.min_seconds,
                 " s of the user standing still in the calibration pose");
        if (o.floor_known && !std::isfinite(o.floor_height)) fail("calibrate: floor_height is not finite");
        // Device poses in the internal frame, joints through the configured offsets (hands: translation only).
        std::vector<RigidPose> pose[3];
        for (int k = 0; k < 3; ++k) pose[k].resize(n);
        for (size_t i = 0; i < n; ++i) {
            for (int k = 0; k < 3; ++k) {
                const DevicePose& d = samples[i].device[k];
                bool finite = true;
                for (double v : d.position) finite = finite && std::isfinite(v);
                const double* r = d.rotation == RotationInput::quaternion ? d.quaternion : d.matrix;
                for (int a = 0; a < (d.rotation == RotationInput::quaternion ? 4 : 9); ++a) finite = finite && std::isfinite(r[a]);
                if (!d.tracked || !finite)
                    fail("calibrate: sample ", i, " (t = ", samples[i].t, " s): the ", kCalibrationDeviceNames[k], " is ",
                         d.tracked ? "not finite" : "not tracked", "; calibrate on a stream with all three devices tracked");
                const body::Mat3<double> R = d.rotation == RotationInput::quaternion
                                                 ? xyzw_to_matrix(d.quaternion)
                                                 : body::quaternion_to_matrix<double>(body::matrix_to_quaternion<double>(
                                                       Eigen::Map<const body::Mat3<double>>(d.matrix)));
                RigidPose& p = pose[k][i];
                p.R = map_.rotation_to_internal(R);
                p.p = map_.position_to_internal(Eigen::Map<const body::Vec3<double>>(d.position)) + p.R * offset_[k].p;
                if (k == 0) p.R = p.R * offset_[0].R;  // the head joint's rotation; controllers stay device rotations
            }
        }
        // Mean poses and the spread: a moving user is an error.
        RigidPose mean[3];
        CalibrationResult res;
        res.seconds = span;
        for (int k = 0; k < 3; ++k) {
            body::Vec3<double> ps = body::Vec3<double>::Zero();
            body::Mat3<double> Rs = body::Mat3<double>::Zero();
            for (const RigidPose& p : pose[k]) {
                ps += p.p;
                Rs += p.R;
            }
            mean[k].p = ps / static_cast<double>(n);
            Eigen::JacobiSVD<body::Mat3<double>> svd(Rs, Eigen::ComputeFullU | Eigen::ComputeFullV);
            mean[k].R = svd.matrixU() * svd.matrixV().transpose();  // the rotation nearest the mean matrix
            double dp = 0, dr = 0;
            for (const RigidPose& p : pose[k]) {
                dp = std::max(dp, (p.p - mean[k].p).norm());
                const double c = std::clamp(((mean[k].R.transpose() * p.R).trace() - 1) / 2, -1.0, 1.0);
                dr = std::max(dr, std::acos(c) * 180.0 / 3.14159265358979323846);
            }
            if (dp > o.max_position_spread_m || dr > o.max_rotation_spread_deg)
                fail("calibrate: the user is moving: the ", kCalibrationDeviceNames[k], " moved ", dp, " m and turned ", dr,
                     " degrees over the ", span, " s (limits ", o.max_position_spread_m, " m, ", o.max_rotation_spread_deg,
                     " degrees); stand still in the calibration pose (docs/tracker.md) and calibrate again");
            res.position_spread_m = std::max(res.position_spread_m, dp);
            res.rotation_spread_deg = std::max(res.rotation_spread_deg, dr);
        }
        // The pose: head upright, wrists at the sides and below the head.
        const body::Vec3<double> up = mean[0].R.col(1);
        const double tilt = std::acos(std::clamp(up.y(), -1.0, 1.0)) * 180.0 / 3.14159265358979323846;
        if (tilt > 20.0)
            fail("calibrate: the head is tilted ", tilt, " degrees from upright (limit 20); stand upright and look straight "
                 "ahead (if the user did, the tracker's frame may not match the data)");
        body::Vec3<double> fwd = mean[0].R.col(2);
        fwd.y() = 0;
        if (fwd.norm() < 1e-6) fail("calibrate: the head's heading is undefined (looking straight up or down)");
        fwd.normalize();
        body::Mat3<double> H;  // rotation about +Y taking +Z to fwd; its columns: left, up, forward
        H.col(0) = body::Vec3<double>(fwd.z(), 0, -fwd.x());
        H.col(1) = body::Vec3<double>(0, 1, 0);
        H.col(2) = fwd;
        const auto cal = calibration_pose_joints(bundle_.skeleton);
        const double a = cal[3 * body::kHead + 1];
        const double b = 0.5 * (cal[3 * body::kLeftWrist + 1] + cal[3 * body::kRightWrist + 1]);
        for (int k = 1; k < 3; ++k) {
            const body::Vec3<double> rel = H.transpose() * (mean[k].p - mean[0].p);  // x: the user's left
            const double side = k == 1 ? rel.x() : -rel.x();
            if (!(side > 0.05) || !(rel.y() < -0.25))
                fail("calibrate: not the calibration pose: the ", kCalibrationDeviceNames[k], " wrist is ", rel.y(),
                     " m below and ", side, " m to the ", k == 1 ? "left" : "right",
                     " of the head (expected the arms hanging at the sides: below by about 0.7 m, beside by 0.1-0.3 m)");
        }
        double s, floor;
        if (o.floor_known) {
            floor = o.floor_height;
            s = (mean[0].p.y() - floor) / a;
        } else {
            s = (mean[0].p.y() - 0.5 * (mean[1].p.y() + mean[2].p.y())) / (a - b);
            floor = mean[0].p.y() - s * a;
        }
        Calibration c;
        c.floor_height = floor;
        c.user_height = s * model_height(bundle_.skeleton);
        c.scale(bundle_.skeleton);  // the plausibility check (0.5 - 2.6 m)
        DeviceOffsets off = options_.offsets;
        for (int k = 1; k < 3; ++k) matrix_to_xyzw(mean[k].R.transpose() * H * calibration_wrist_rotation(k), off[k].rotation_xyzw);
        res.calibration = c;
        res.offsets = off;
        // Apply.
        options_.calibration = c;
        options_.offsets = off;
        for (int k = 1; k < 3; ++k) offset_[k].R = xyzw_to_matrix(off[k].rotation_xyzw);
        scale_ = c.scale(bundle_.skeleton);
        rest_ = scaled_rest_joints(bundle_.skeleton, scale_);
        reset();
        return res;
    }

    // Called with the pose of every 30 fps tick as it is computed (a push may run several ticks; push()
    // returns only the newest). Empty: off. Setting it may allocate; calling it does not.
    void set_tick_callback(std::function<void(const BodyPose&)> f) { on_tick_ = std::move(f); }

    const BodyPose& pose() const { return pose_; }
    const TrackerOptions& options() const { return options_; }
    const ModelBundle& bundle() const { return bundle_; }
    double scale() const { return scale_; }
    // Rest joints after the user-height scale, [22 * 3], internal frame.
    const double* rest_joints() const { return rest_.data(); }
    // The newest model frame's raw output (132 6D values), for comparisons with eval.
    const float* raw_output() const { return raw6d_; }

private:
    static constexpr double kTickSlack = 1e-6;  // seconds: a push this close before a tick still gets it

    struct DeviceState {
        bool has_good = false;
        RigidPose good;           // last good joint pose (internal frame, user space)
        double good_time = 0;
        bool relative = false;    // held relative to the head
        RigidPose rel;            // pose in the head's frame
    };

    void init_pose_identity() {
        for (int j = 0; j < kPoseJoints; ++j) {
            for (int a = 0; a < 9; ++a) pose_.local_rotations[j][a] = pose_.global_rotations[j][a] = a % 4 == 0 ? 1.0 : 0.0;
            for (int a = 0; a < 4; ++a) pose_.local_quaternions[j][a] = pose_.global_quaternions[j][a] = a == 3 ? 1.0 : 0.0;
            for (int a = 0; a < 3; ++a) pose_.global_positions[j][a] = 0;
        }
        for (double& v : pose_.root_translation) v = 0;
        for (auto& r : pose_.inputs) r = InputReport{};
    }

    // Checks one sample and turns it into a joint pose (internal frame, floor removed, offset applied).
    // Returns false only for the head when no good head pose exists yet.
    bool resolve(int k, const DevicePose& d, double t, const RigidPose* head, RigidPose& out, InputReport& report) {
        DeviceState& s = dev_[k];
        uint32_t reasons = kReasonNone;
        RigidPose joint;
        if (!d.tracked) {
            reasons |= kReasonNotTracked;
        } else {
            body::Mat3<double> R;
            bool finite = std::isfinite(d.position[0]) && std::isfinite(d.position[1]) && std::isfinite(d.position[2]);
            if (d.rotation == RotationInput::quaternion) {
                for (double v : d.quaternion) finite = finite && std::isfinite(v);
                if (finite) {
                    const double n = std::sqrt(d.quaternion[0] * d.quaternion[0] + d.quaternion[1] * d.quaternion[1] +
                                               d.quaternion[2] * d.quaternion[2] + d.quaternion[3] * d.quaternion[3]);
                    if (!(std::fabs(n - 1) <= options_.limits.quaternion_tolerance)) reasons |= kReasonBadRotation;
                    else R = xyzw_to_matrix(d.quaternion);  // normalizes
                }
            } else {
                for (double v : d.matrix) finite = finite && std::isfinite(v);
                if (finite) {
                    const Eigen::Map<const body::Mat3<double>> M(d.matrix);
                    const double dev = (M.transpose() * M - body::Mat3<double>::Identity()).cwiseAbs().maxCoeff();
                    if (!(dev <= options_.limits.matrix_tolerance) || !(M.determinant() > 0)) reasons |= kReasonBadRotation;
                    else R = body::quaternion_to_matrix<double>(body::matrix_to_quaternion<double>(M));  // re-orthonormalized
                }
            }
            if (!finite) reasons |= kReasonNonFinite;
            if (reasons == kReasonNone) {
                RigidPose dev;
                dev.p = map_.position_to_internal(Eigen::Map<const body::Vec3<double>>(d.position));
                dev.p.y() -= options_.calibration.floor_height;
                dev.R = map_.rotation_to_internal(R);
                joint.p = dev.p + dev.R * offset_[k].p;
                joint.R = dev.R * offset_[k].R;
                // The jump limit scales with the time since the last good sample: the same speed bound at
                // any push rate (a fixed per-push limit would be loose at 120 Hz and strict at 10 Hz).
                if (s.has_good && t - s.good_time <= options_.limits.hold_seconds &&
                    (joint.p - s.good.p).norm() > options_.limits.max_jump_m * kModelFps * (t - s.good_time))
                    reasons |= kReasonJump;
            }
        }
        report.reasons = reasons;
        if (reasons == kReasonNone) {
            s.has_good = true;
            s.good = joint;
            s.good_time = t;
            s.relative = false;
            out = joint;
            report.status = InputStatus::used;
            return true;
        }
        if (!s.has_good) {
            if (k == 0) {
                report.status = InputStatus::missing;
                return false;
            }
            // The rest skeleton's wrist relative to the head joint, in the head's frame.
            const int j = body::kTrackedJoints[k];
            const body::Vec3<double> rel(rest_[3 * j] - rest_[3 * body::kHead], rest_[3 * j + 1] - rest_[3 * body::kHead + 1],
                                         rest_[3 * j + 2] - rest_[3 * body::kHead + 2]);
            out.p = head->p + head->R * rel;
            out.R = head->R;
            report.status = InputStatus::default_pose;
            return true;
        }
        if (k != 0 && t - s.good_time > options_.limits.hold_seconds) {
            if (!s.relative) {  // switch to following the head, continuously from the held pose
                s.relative = true;
                s.rel.p = head->R.transpose() * (s.good.p - head->p);
                s.rel.R = head->R.transpose() * s.good.R;
            }
            out.p = head->p + head->R * s.rel.p;
            out.R = head->R * s.rel.R;
            report.status = InputStatus::held_relative;
            return true;
        }
        out = s.good;
        report.status = InputStatus::held;
        return true;
    }

    // The warnings about the input (see TrackerWarning); head: this push's head joint (internal, floor removed).
    void check_plausibility(double t, const RigidPose& head) {
        if (have_sample_ && t - t_prev_ > 1.0 / options_.limits.min_push_rate_hz && t - t_prev_ <= options_.limits.max_gap_seconds)
            pose_.warnings |= kWarningLowPushRate;
        auto sustained = [t](bool cond, double& since, double seconds) {
            if (!cond) {
                since = -1;
                return false;
            }
            if (since < 0) since = t;
            return t - since > seconds;
        };
        // Jumps are judged per whole second of pushes (a held head is re-acquired after hold_seconds, so
        // a teleporting stream alternates rejected and accepted samples): the verdict of one second
        // holds through the next.
        const InputReport& head_input = pose_.inputs[0];
        if (jump_second_start_ < 0 || t - jump_second_start_ >= kHeadJumpSeconds) {
            if (jump_second_start_ >= 0 && t - jump_second_start_ < 2 * kHeadJumpSeconds)
                head_jumping_ = jump_second_rejected_ >= 3 && 2 * jump_second_rejected_ > jump_second_pushes_;
            else
                head_jumping_ = false;  // a gap: no verdict
            jump_second_start_ = t;
            jump_second_pushes_ = jump_second_rejected_ = 0;
        }
        if (!(head_input.reasons & kReasonNotTracked)) {
            ++jump_second_pushes_;
            if (head_input.reasons & kReasonJump) ++jump_second_rejected_;
        }
        if (head_jumping_) pose_.warnings |= kWarningHeadJumps;
        if (head_input.status != InputStatus::used) return;  // judge only fresh head samples
        if (sustained(head.p.y() < 0, below_floor_since_, kHeadBelowFloorSeconds)) pose_.warnings |= kWarningHeadBelowFloor;
        const double up_y = head.R(1, 1);  // the head's up axis (R e_y), its vertical component
        if (sustained(up_y < std::cos(kHeadTiltDegrees * 3.14159265358979323846 / 180.0), tilted_since_, kHeadTiltSeconds))
            pose_.warnings |= kWarningHeadTilted;
    }

    static void interpolate(const RigidPose& a, const RigidPose& b, double w, RigidPose& out) {
        if (w >= 1.0) {
            out = b;
        } else if (w <= 0.0) {
            out = a;
        } else {
            out.p = (1.0 - w) * a.p + w * b.p;
            out.R = body::slerp<double>(a.R, b.R, w);
        }
    }

    // Output of the newest model frame; head: the tracked head joint (internal frame, floor removed).
    void finish_pose(const body::Vec3<double>& head) {
        double local[9 * kPoseJoints], global[9 * kPoseJoints], joints[3 * kPoseJoints];
        for (int j = 0; j < kPoseJoints; ++j) {
            double x6[6];
            for (int a = 0; a < 6; ++a) x6[a] = static_cast<double>(raw6d_[6 * j + a]);
            body::rot6d_to_matrix<double>(x6, local + 9 * j, body::Rot6dLayout::columns);
        }
        body::forward_kinematics_frame<double>(local, nullptr, rest_.data(), global, joints);
        body::Vec3<double> shift = head - Eigen::Map<const body::Vec3<double>>(joints + 3 * body::kHead);
        shift.y() += options_.calibration.floor_height;
        for (int j = 0; j < kPoseJoints; ++j) {
            const body::Vec3<double> p = Eigen::Map<const body::Vec3<double>>(joints + 3 * j) + shift;
            map_.position_from_internal(p.data(), pose_.global_positions[j]);
            const body::Mat3<double> L = map_.rotation_from_internal(Eigen::Map<const body::Mat3<double>>(local + 9 * j));
            const body::Mat3<double> G = map_.rotation_from_internal(Eigen::Map<const body::Mat3<double>>(global + 9 * j));
            Eigen::Map<body::Mat3<double>>(pose_.local_rotations[j]) = L;
            Eigen::Map<body::Mat3<double>>(pose_.global_rotations[j]) = G;
            matrix_to_xyzw(L, pose_.local_quaternions[j]);
            matrix_to_xyzw(G, pose_.global_quaternions[j]);
        }
        std::copy(pose_.global_positions[0], pose_.global_positions[0] + 3, pose_.root_translation);
        pose_.valid = true;
        pose_.frames_seen = frames_seen_;
        pose_.cold_start = frames_seen_ < window_;
    }

    ModelBundle bundle_;
    std::unique_ptr<StreamingPipeline> own_pipeline_;  // null for a stream of a TrackerBatch
    StreamingPipeline* pipeline_ = nullptr;             // own_pipeline_ or the batch's shared one
    TrackerOptions options_;
    FrameMap map_;
    RigidPose offset_[3];
    double scale_ = 1;
    std::array<double, 3 * body::kNumJoints> rest_{};
    int64_t window_ = 1;

    BodyPose pose_{};
    bool have_sample_ = false;
    double t_prev_ = 0, t0_ = 0;
    int64_t tick_ = 0;
    RigidPose prev_[3];
    DeviceState dev_[3];
    data::TrackedFrame<double> prev_frame_{};
    bool have_prev_frame_ = false;
    int64_t frames_seen_ = 0;
    double below_floor_since_ = -1, tilted_since_ = -1;  // when the head went below the floor / tilted (-1: it is not)
    double jump_second_start_ = -1;                      // the second of pushes being counted for kWarningHeadJumps
    int jump_second_pushes_ = 0, jump_second_rejected_ = 0;
    bool head_jumping_ = false;                          // the last whole second's verdict
    int64_t stream_ = 0;  // this tracker's stream of *pipeline_
    std::vector<PendingTick> pending_;  // the ticks of the current push
    float x32_[data::kSparseSignalSize] = {};
    float raw6d_[6 * kPoseJoints] = {};
    std::function<void(const BodyPose&)> on_tick_;
};

}  // namespace sparsepose::runtime
