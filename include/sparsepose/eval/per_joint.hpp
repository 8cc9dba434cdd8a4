#pragma once
// Per-joint error kernels: for each frame t of one sequence, the SUM over a joint set of a per-joint
// quantity and the COUNT of terms, already in the reported unit (cm, cm/s, deg, 10^2 m/s^3). Sums and
// counts add over frames and sequences; a metric is sum / count (docs/metrics.md).
//
//   positions: [N, 22, 3] meters    rotations: [N, 22, 3, 3]    joints: indices into the 22
//   result:    FrameSums with sum[N], count[N]; frames where a quantity is undefined have count 0
//              (velocity: t = 0; jerk: t < 3)
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <vector>

#include "../core/error.hpp"
#include "../core/tensor.hpp"
#include "joint_sets.hpp"

namespace sparsepose::eval {

struct FrameSums {
    std::vector<double> sum;    // [N]
    std::vector<double> count;  // [N] number of terms in sum[t]

    FrameSums() = default;
    explicit FrameSums(int64_t frames) : sum(static_cast<size_t>(frames), 0.0), count(static_cast<size_t>(frames), 0.0) {}
    int64_t frames() const { return static_cast<int64_t>(sum.size()); }
};

inline constexpr double kCmPerMeter = 100.0;
inline constexpr double kDegPerRad = 57.295779513082320876798154814105;  // 180 / pi

namespace detail {
inline Eigen::Map<const Eigen::Vector3d> joint_pos(const Tensor<double>& p, int64_t t, int j) {
    return Eigen::Map<const Eigen::Vector3d>(p.data() + (t * kNumJoints + j) * 3);
}
inline Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> joint_rot(const Tensor<double>& r, int64_t t, int j) {
    return Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(r.data() + (t * kNumJoints + j) * 9);
}
inline void check_joints(const char* op, const std::vector<int>& joints) {
    if (joints.empty()) fail(op, ": empty joint set");
    for (int j : joints)
        if (j < 0 || j >= kNumJoints) fail(op, ": joint index ", j, " is outside [0, ", kNumJoints, ")");
}
inline void check_same_positions(const char* op, const Tensor<double>& a, const Tensor<double>& b) {
    if (a.rank() != 3 || a.dim(1) != kNumJoints || a.dim(2) != 3 || a.shape() != b.shape())
        fail(op, ": positions must both be [N, 22, 3], got ", a.shape().str(), " and ", b.shape().str());
}
inline void check_fps(const char* op, double fps) {
    if (!(fps > 0.0) || !std::isfinite(fps)) fail(op, ": fps must be positive and finite, got ", fps);
}
}  // namespace detail

// Position error: sum_j ||p_hat[t, j] - p[t, j]||_2 * 100 (cm), count |joints|.
inline FrameSums position_error_sums(const Tensor<double>& pred, const Tensor<double>& truth, const std::vector<int>& joints) {
    detail::check_same_positions("position_error_sums", pred, truth);
    detail::check_joints("position_error_sums", joints);
    FrameSums out(pred.dim(0));
    for (int64_t t = 0; t < pred.dim(0); ++t) {
        double s = 0.0;
        for (int j : joints) s += (detail::joint_pos(pred, t, j) - detail::joint_pos(truth, t, j)).norm();
        out.sum[static_cast<size_t>(t)] = s * kCmPerMeter;
        out.count[static_cast<size_t>(t)] = static_cast<double>(joints.size());
    }
    return out;
}

// Velocity error at t >= 1: sum_j ||(p_hat[t] - p_hat[t-1]) * fps - (p[t] - p[t-1]) * fps||_2 * 100 (cm/s).
inline FrameSums velocity_error_sums(const Tensor<double>& pred, const Tensor<double>& truth, const std::vector<int>& joints,
                                     double fps) {
    detail::check_same_positions("velocity_error_sums", pred, truth);
    detail::check_joints("velocity_error_sums", joints);
    detail::check_fps("velocity_error_sums", fps);
    FrameSums out(pred.dim(0));
    for (int64_t t = 1; t < pred.dim(0); ++t) {
        double s = 0.0;
        for (int j : joints) {
            Eigen::Vector3d vp = (detail::joint_pos(pred, t, j) - detail::joint_pos(pred, t - 1, j)) * fps;
            Eigen::Vector3d vt = (detail::joint_pos(truth, t, j) - detail::joint_pos(truth, t - 1, j)) * fps;
            s += (vp - vt).norm();
        }
        out.sum[static_cast<size_t>(t)] = s * kCmPerMeter;
        out.count[static_cast<size_t>(t)] = static_cast<double>(joints.size());
    }
    return out;
}

// Jitter (AGRoL's jerk, assigned to the LAST of its four frames so it is causal), t >= 3:
//   sum_j ||(p[t] - 3 p[t-1] + 3 p[t-2] - p[t-3]) * fps^3||_2 / 100   (unit 10^2 m/s^3)
inline constexpr double kJitterUnitPerMs3 = 0.01;  // 1 m/s^3 = 0.01 x (10^2 m/s^3)
inline FrameSums jerk_sums(const Tensor<double>& positions, const std::vector<int>& joints, double fps) {
    detail::check_same_positions("jerk_sums", positions, positions);
    detail::check_joints("jerk_sums", joints);
    detail::check_fps("jerk_sums", fps);
    const double fps3 = fps * fps * fps;
    FrameSums out(positions.dim(0));
    for (int64_t t = 3; t < positions.dim(0); ++t) {
        double s = 0.0;
        for (int j : joints) {
            Eigen::Vector3d d3 = detail::joint_pos(positions, t, j) - 3.0 * detail::joint_pos(positions, t - 1, j) +
                                 3.0 * detail::joint_pos(positions, t - 2, j) - detail::joint_pos(positions, t - 3, j);
            s += (d3 * fps3).norm();
        }
        out.sum[static_cast<size_t>(t)] = s * kJitterUnitPerMs3;
        out.count[static_cast<size_t>(t)] = static_cast<double>(joints.size());
    }
    return out;
}

enum class MpjreDefinition {
    geodesic,          // angle of R_hat^T R in [0, 180] deg over the 22 local rotations (the default)
    geodesic_capped90,  // the paper code's acos(clamp((tr - 1) / 2, 0, 1)): capped at 90 deg, 22 joints
    agrol_axis_angle,    // AGRoL: mean |wrap(aa - aa_hat)| over the 3 axis-angle components of joints 1..21
};

// geodesic angle between two rotations, radians in [0, pi], from atan2(sin, cos) (stable near 0 and pi).
inline double geodesic_angle(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
    Eigen::Matrix3d r = a.transpose() * b;
    double c = 0.5 * (r.trace() - 1.0);
    double s = 0.5 * Eigen::Vector3d(r(2, 1) - r(1, 2), r(0, 2) - r(2, 0), r(1, 0) - r(0, 1)).norm();
    return std::atan2(s, c);
}

// Axis-angle vector (angle in [0, pi] times the unit axis) of a rotation matrix.
inline Eigen::Vector3d axis_angle_of(const Eigen::Matrix3d& r) {
    Eigen::AngleAxisd aa(r);
    return aa.angle() * aa.axis();
}

// Rotation error of frame t in degrees: see MpjreDefinition for the terms and their count.
inline FrameSums rotation_error_sums(const Tensor<double>& pred, const Tensor<double>& truth, MpjreDefinition def) {
    if (pred.rank() != 4 || pred.dim(1) != kNumJoints || pred.dim(2) != 3 || pred.dim(3) != 3 || pred.shape() != truth.shape())
        fail("rotation_error_sums: rotations must both be [N, 22, 3, 3], got ", pred.shape().str(), " and ",
             truth.shape().str());
    constexpr double kPi = 3.14159265358979323846;
    FrameSums out(pred.dim(0));
    for (int64_t t = 0; t < pred.dim(0); ++t) {
        double s = 0.0;
        double n = 0.0;
        if (def == MpjreDefinition::agrol_axis_angle) {
            for (int j = 1; j < kNumJoints; ++j) {
                Eigen::Vector3d d = axis_angle_of(detail::joint_rot(truth, t, j)) - axis_angle_of(detail::joint_rot(pred, t, j));
                for (int k = 0; k < 3; ++k) s += std::abs(std::remainder(d[k], 2.0 * kPi));  // wrap to [-pi, pi]
                n += 3.0;
            }
        } else {
            for (int j = 0; j < kNumJoints; ++j) {
                Eigen::Matrix3d a = detail::joint_rot(pred, t, j), b = detail::joint_rot(truth, t, j);
                // Capped: the paper code's acos(clamp((tr - 1) / 2, 0, 1)) equals min(angle, 90 deg); the
                // min form keeps atan2's accuracy near 0 (acos near 1 loses half the digits).
                double angle = geodesic_angle(a, b);
                s += def == MpjreDefinition::geodesic ? angle : std::min(angle, 0.5 * kPi);
                n += 1.0;
            }
        }
        out.sum[static_cast<size_t>(t)] = s * kDegPerRad;
        out.count[static_cast<size_t>(t)] = n;
    }
    return out;
}

}  // namespace sparsepose::eval
