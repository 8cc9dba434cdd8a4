#pragma once
// AMASS Z-up world -> the internal Y-up world (docs/design.md, Conventions).
//
// M maps (x, y, z) -> (y, z, x):  M = [[0, 1, 0], [0, 0, 1], [1, 0, 0]]  (a rotation, det +1).
// Rotating the whole body (every joint, not only the translation): since the pelvis sits at
// J0 + trans and the root orientation rotates the body about J0,
//   R_root' = M R_root
//   trans'  = M (trans + J0) - J0
// with J0 the rest pelvis of the body the positions will be computed with (neutral at beta = 0 by
// default; body::Skeleton::joint(0, k)). Then FK(J, pose') + trans' = M (FK(J, pose) + trans) for
// every joint. (The paper code uses trans' = M trans, which shifts every joint by J0 - M J0, about
// 0.34 m for the neutral body; not done here.)
//
//   poses [frames, 22, 3] (only joint 0 changes), trans [frames, 3]; in place.
#include "../body/rotations.hpp"
#include "../core/error.hpp"
#include "motion.hpp"

namespace sparsepose::data {

// The fixed Z-up -> Y-up rotation, row-major.
inline constexpr double kZupToYup[9] = {0, 1, 0, 0, 0, 1, 1, 0, 0};

// Applies the whole-body frame change to one frame: root axis-angle [3] and trans [3], in place.
inline void z_up_to_y_up_frame(double* root_axis_angle, double* trans, const double J0[3]) {
    using body::Mat3;
    using body::Vec3;
    const Mat3<double> M = Eigen::Map<const Mat3<double>>(kZupToYup);
    const Vec3<double> r(root_axis_angle[0], root_axis_angle[1], root_axis_angle[2]);
    const Vec3<double> r2 = body::matrix_to_axis_angle<double>(M * body::axis_angle_to_matrix<double>(r));
    const Vec3<double> j0(J0[0], J0[1], J0[2]);
    const Vec3<double> t(trans[0], trans[1], trans[2]);
    const Vec3<double> t2 = M * (t + j0) - j0;
    for (int k = 0; k < 3; ++k) {
        root_axis_angle[k] = r2[k];
        trans[k] = t2[k];
    }
}

// Moves a Z-up motion into the Y-up frame (J0: rest pelvis of the body in use). Errors if the
// motion is already Y-up.
inline void to_y_up(Motion& m, const double J0[3]) {
    if (m.frame == WorldFrame::y_up) fail("to_y_up: motion '", m.name, "' is already in the Y-up frame");
    if (m.poses.size() != static_cast<size_t>(m.frames()) * kPoseWidth)
        fail("to_y_up: motion '", m.name, "' has inconsistent poses / trans sizes");
    for (int64_t t = 0; t < m.frames(); ++t) z_up_to_y_up_frame(m.pose(t), m.trans.data() + 3 * t, J0);
    m.frame = WorldFrame::y_up;
}

}  // namespace sparsepose::data
