#pragma once
// The motion one test sequence contributes to the metrics, its input checks, and the two position
// frames the position metrics use (docs/metrics.md).
//
//   rotations: [N, 22, 3, 3]  local joint rotations (joint 0 = root orientation in the world), row-major R
//   positions: [N, 22, 3]     world joint positions, meters, internal Y-up frame, one frame per 1/fps s
//   head:      [N, 3]         the tracked (true) head position in the world, meters
//
// The predicted sequence's translation never matters: every position metric works either relative to
// the pelvis or after head alignment, p_hat - p_hat[15] + head (AvatarPoser / AGRoL / the paper).
#include <cmath>
#include <string>

#include "../core/error.hpp"
#include "../core/tensor.hpp"
#include "joint_sets.hpp"

namespace sparsepose::eval {

struct MotionSequence {
    Tensor<double> rotations;  // [N, 22, 3, 3]
    Tensor<double> positions;  // [N, 22, 3]

    int64_t frames() const { return positions.defined() && positions.rank() >= 1 ? positions.dim(0) : 0; }
};

namespace detail {
inline void check_finite(const std::string& what, const Tensor<double>& t, int64_t per_frame) {
    for (int64_t i = 0; i < t.numel(); ++i)
        if (!std::isfinite(t[i]))
            fail(what, ": non-finite value ", t[i], " at frame ", i / per_frame, " (flat index ", i, ", shape ",
                 t.shape().str(), ")");
}
}  // namespace detail

// Largest deviation from orthonormality accepted for a rotation matrix, max_ij |R^T R - I|_ij.
// Float predictions converted to double are about 1e-7 off; anything past 1e-4 is not a rotation.
inline constexpr double kRotationTolerance = 1e-4;

// Checks shapes, finiteness and that every rotation is a proper rotation matrix. `name` (e.g.
// "eval: predicted motion") prefixes every message.
inline void validate_sequence(const std::string& name, const MotionSequence& m) {
    if (!m.positions.defined()) fail(name, ": positions are missing (need [N, 22, 3])");
    if (!m.rotations.defined()) fail(name, ": rotations are missing (need [N, 22, 3, 3])");
    const Shape& ps = m.positions.shape();
    const Shape& rs = m.rotations.shape();
    if (ps.rank() != 3 || ps[1] != kNumJoints || ps[2] != 3)
        fail(name, ": positions have shape ", ps.str(), ", need [N, 22, 3]");
    if (rs.rank() != 4 || rs[1] != kNumJoints || rs[2] != 3 || rs[3] != 3)
        fail(name, ": rotations have shape ", rs.str(), ", need [N, 22, 3, 3]");
    if (rs[0] != ps[0])
        fail(name, ": rotations ", rs.str(), " and positions ", ps.str(), " have different frame counts");
    if (ps[0] == 0) fail(name, ": the sequence has no frames");
    detail::check_finite(name + " positions", m.positions, kNumJoints * 3);
    detail::check_finite(name + " rotations", m.rotations, kNumJoints * 9);
    for (int64_t t = 0; t < rs[0]; ++t)
        for (int j = 0; j < kNumJoints; ++j) {
            Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> r(m.rotations.data() + (t * kNumJoints + j) * 9);
            double dev = (r.transpose() * r - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
            if (!(dev <= kRotationTolerance) || r.determinant() <= 0.0)
                fail(name, ": rotation of frame ", t, " joint ", j, " is not a rotation matrix (max |R^T R - I| = ",
                     dev, ", det = ", r.determinant(), ")");
        }
}

// Checks a predicted / true pair and the head track against each other.
inline void validate_pair(const MotionSequence& pred, const MotionSequence& truth, const Tensor<double>& head) {
    validate_sequence("eval: predicted motion", pred);
    validate_sequence("eval: true motion", truth);
    if (pred.frames() != truth.frames())
        fail("eval: predicted motion has ", pred.frames(), " frames but the true motion has ", truth.frames());
    if (!head.defined()) fail("eval: head positions are missing (need [", truth.frames(), ", 3])");
    if (head.rank() != 2 || head.dim(0) != truth.frames() || head.dim(1) != 3)
        fail("eval: head positions have shape ", head.shape().str(), ", need [", truth.frames(), ", 3]");
    detail::check_finite("eval: head positions", head, 3);
}

// The true head joint, positions[:, 15], as an [N, 3] head track (when the tracked head is the joint).
inline Tensor<double> head_track(const Tensor<double>& positions) {
    const int64_t n = positions.dim(0);
    Tensor<double> h(Shape{n, 3});
    for (int64_t t = 0; t < n; ++t)
        for (int k = 0; k < 3; ++k) h[t * 3 + k] = positions[(t * kNumJoints + kHeadJoint) * 3 + k];
    return h;
}

// p - p[:, 0]: joints relative to the pelvis (the paper's MPJPE frame).  [N, 22, 3] -> [N, 22, 3]
inline Tensor<double> pelvis_relative(const Tensor<double>& positions) {
    Tensor<double> out = positions.clone();
    const int64_t n = positions.dim(0);
    for (int64_t t = 0; t < n; ++t)
        for (int j = 0; j < kNumJoints; ++j)
            for (int k = 0; k < 3; ++k)
                out[(t * kNumJoints + j) * 3 + k] -= positions[(t * kNumJoints + kPelvisJoint) * 3 + k];
    return out;
}

// p - p[:, 15] + head: head alignment (AvatarPoser / AGRoL; the paper's Global MPJPE).
//   positions [N, 22, 3], head [N, 3] -> [N, 22, 3]
inline Tensor<double> head_aligned(const Tensor<double>& positions, const Tensor<double>& head) {
    Tensor<double> out = positions.clone();
    const int64_t n = positions.dim(0);
    for (int64_t t = 0; t < n; ++t)
        for (int j = 0; j < kNumJoints; ++j)
            for (int k = 0; k < 3; ++k)
                out[(t * kNumJoints + j) * 3 + k] += head[t * 3 + k] - positions[(t * kNumJoints + kHeadJoint) * 3 + k];
    return out;
}

}  // namespace sparsepose::eval
