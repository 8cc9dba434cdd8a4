#pragma once
// Frame-rate resampling of a Motion (default target 30 fps, docs/design.md, Conventions).
//
//   poses [N, 22, 3] axis-angle, trans [N, 3] at fps  ->  [K, 22, 3], [K, 3] at the new rate
//
// interpolate (default): exact target rate. Output frame k is the pose at time k / target, i.e. at
//   source position s = k * fps / target, k = 0 .. K-1 with K = floor((N - 1) * target / fps) + 1
//   (no frame past the last source frame). With i = floor(s), a = s - i: every joint rotation is
//   slerp(R_i, R_{i+1}, a) (through unit quaternions, shorter arc), the translation
//   (1 - a) trans_i + a trans_{i+1}. When s is an integer the source frame is copied bit for bit,
//   so 120 -> 30 and 60 -> 30 pick every 4th / 2nd frame exactly.
// stride: the paper code's subsampling (the authors' released code): fr = int(source_fps) (truncation, on
//   the rate as stored), and if fr > target, factor = round(fr / target) (Python's round: ties to
//   even) and frames [::factor]; the new rate is fr / factor (59.99999 -> 59 / 2 = 29.5 fps).
//   Rates at or below the target are left unchanged.
#include <cfenv>
#include <cmath>
#include <string>

#include "../body/rotations.hpp"
#include "../core/error.hpp"
#include "motion.hpp"

namespace sparsepose::data {

enum class ResampleMethod { interpolate, stride };

inline const char* resample_method_name(ResampleMethod m) { return m == ResampleMethod::stride ? "stride" : "interpolate"; }

inline ResampleMethod parse_resample_method(const std::string& s) {
    if (s == "interpolate") return ResampleMethod::interpolate;
    if (s == "stride") return ResampleMethod::stride;
    fail("resample: unknown method '", s, "' (expected interpolate or stride)");
}

// Number of output frames of the interpolating resampler.
inline int64_t interpolated_frame_count(int64_t n, double fps, double target) {
    if (n < 1) return 0;
    // A small tolerance so that an exact last sample (e.g. 121 frames at 120 fps -> 31 at 30) is kept
    // despite rounding in the division.
    return static_cast<int64_t>(std::floor(static_cast<double>(n - 1) * target / fps + 1e-9)) + 1;
}

// One interpolated frame at source position s in [0, n - 1].
inline void interpolate_frame(const Motion& m, double s, double* pose_out, double* trans_out) {
    const int64_t n = m.frames();
    int64_t i = static_cast<int64_t>(std::floor(s));
    if (i >= n - 1) i = n - 1;
    const double a = s - static_cast<double>(i);
    if (a <= 0.0 || i == n - 1) {
        for (int k = 0; k < kPoseWidth; ++k) pose_out[k] = m.pose(i)[k];
        for (int k = 0; k < 3; ++k) trans_out[k] = m.trans[static_cast<size_t>(3 * i + k)];
        return;
    }
    using V = body::Vec3<double>;
    for (int j = 0; j < kMotionJoints; ++j) {
        const double* r0 = m.pose(i) + 3 * j;
        const double* r1 = m.pose(i + 1) + 3 * j;
        const auto q0 = body::axis_angle_to_quaternion<double>(V(r0[0], r0[1], r0[2]));
        const auto q1 = body::axis_angle_to_quaternion<double>(V(r1[0], r1[1], r1[2]));
        const V r = body::quaternion_to_axis_angle<double>(body::slerp<double>(q0, q1, a));
        for (int k = 0; k < 3; ++k) pose_out[3 * j + k] = r[k];
    }
    for (int k = 0; k < 3; ++k)
        trans_out[k] = (1.0 - a) * m.trans[static_cast<size_t>(3 * i + k)] + a * m.trans[static_cast<size_t>(3 * (i + 1) + k)];
}

// Exact-rate resampling by interpolation (see the header comment).
inline Motion resample_interpolate(const Motion& m, double target_fps = 30.0) {
    if (!(target_fps > 0) || !std::isfinite(target_fps)) fail("resample: target rate ", target_fps, " is not positive");
    if (!(m.fps > 0)) fail("resample: motion '", m.name, "' has frame rate ", m.fps);
    Motion out = m;
    if (m.fps == target_fps) return out;
    const int64_t n = m.frames();
    const int64_t K = interpolated_frame_count(n, m.fps, target_fps);
    out.poses.assign(static_cast<size_t>(K) * kPoseWidth, 0.0);
    out.trans.assign(static_cast<size_t>(K) * 3, 0.0);
    for (int64_t k = 0; k < K; ++k) {
        // s = k * fps / target, computed so that integer ratios give integer positions exactly.
        double s = static_cast<double>(k) * m.fps / target_fps;
        if (s > static_cast<double>(n - 1)) s = static_cast<double>(n - 1);
        interpolate_frame(m, s, out.pose(k), out.trans.data() + 3 * k);
    }
    out.fps = target_fps;
    return out;
}

// The paper code's stride subsampling (see the header comment).
inline Motion resample_stride(const Motion& m, double target_fps = 30.0) {
    if (!(target_fps > 0) || !std::isfinite(target_fps)) fail("resample: target rate ", target_fps, " is not positive");
    const double raw = m.source_fps > 0 ? m.source_fps : m.fps;
    const double fr = std::trunc(raw);  // Python int()
    Motion out = m;
    if (!(fr > target_fps)) return out;
    const int old_mode = std::fegetround();
    std::fesetround(FE_TONEAREST);
    const auto factor = static_cast<int64_t>(std::nearbyint(fr / target_fps));  // ties to even, as Python round
    std::fesetround(old_mode);
    const int64_t n = m.frames();
    const int64_t K = (n + factor - 1) / factor;
    out.poses.resize(static_cast<size_t>(K) * kPoseWidth);
    out.trans.resize(static_cast<size_t>(K) * 3);
    for (int64_t k = 0; k < K; ++k) {
        for (int c = 0; c < kPoseWidth; ++c) out.pose(k)[c] = m.pose(k * factor)[c];
        for (int c = 0; c < 3; ++c) out.trans[static_cast<size_t>(3 * k + c)] = m.trans[static_cast<size_t>(3 * k * factor + c)];
    }
    out.fps = fr / static_cast<double>(factor);
    return out;
}

inline Motion resample(const Motion& m, double target_fps, ResampleMethod method) {
    return method == ResampleMethod::stride ? resample_stride(m, target_fps) : resample_interpolate(m, target_fps);
}

}  // namespace sparsepose::data
