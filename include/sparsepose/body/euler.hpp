#pragma once
// Euler angles (Tait-Bryan, three distinct axes) <-> rotation matrices, as BVH files use them.
//
// Shapes: R [3, 3] row-major (v_parent = R v_local, rotations.hpp), angles [3] radians, one per axis of
// `order`.
//
// Convention: an order "ZYX" means R = Rz(a0) Ry(a1) Rx(a2): the matrices are multiplied in the order
// the axes are listed (the BVH reading of "CHANNELS 3 Zrotation Yrotation Xrotation"). Axis rotations
// are right-handed: Rx(t) = [[1, 0, 0], [0, cos t, -sin t], [0, sin t, cos t]], and cyclically.
//
// Decomposition, gimbal-safe: for axes (i, j, k) with parity s = +1 for an even permutation of
// (x, y, z) (XYZ, YZX, ZXY) and -1 for an odd one,
//   a1 = atan2(s R_ik, hypot(R_ii, R_ij))        in [-pi/2, pi/2], never NaN
//   a0 = atan2(-s R_jk, R_kk)                    (atan2(0, 0) = 0 at the singularity)
//   a2 = the angle of M = (R_i(a0) R_j(a1))^T R, which is a rotation about axis k,
//        read off as atan2(M_(k+2)(k+1), M_(k+1)(k+1)) (indices mod 3)
// Computing a2 from the remainder instead of from R's own entries keeps the product exact at and near
// a1 = +-pi/2, where a0 and a2 are no longer separately defined (only their sum or difference is): the
// reconstruction error stays at rounding level for every rotation (tests/test_io_bvh.cpp checks the
// singularity and 1e-7 rad from it).
#include <array>
#include <cmath>
#include <string>

#include "../core/error.hpp"
#include "rotations.hpp"

namespace sparsepose::body {

// An order of three distinct axes, 0 = x, 1 = y, 2 = z. Parsed from "ZYX", "xyz", ...
struct EulerOrder {
    std::array<int, 3> axes{2, 1, 0};

    static EulerOrder parse(const std::string& s) {
        EulerOrder o;
        if (s.size() != 3) fail("euler order '", s, "': expected three letters from X, Y, Z (e.g. ZYX)");
        for (int n = 0; n < 3; ++n) {
            const char c = s[static_cast<size_t>(n)];
            const int a = (c == 'x' || c == 'X') ? 0 : (c == 'y' || c == 'Y') ? 1 : (c == 'z' || c == 'Z') ? 2 : -1;
            if (a < 0) fail("euler order '", s, "': '", c, "' is not an axis (X, Y or Z)");
            o.axes[static_cast<size_t>(n)] = a;
        }
        if (o.axes[0] == o.axes[1] || o.axes[1] == o.axes[2] || o.axes[0] == o.axes[2])
            fail("euler order '", s, "': the three axes must be distinct (Tait-Bryan angles)");
        return o;
    }
    std::string str() const {
        std::string s;
        for (int a : axes) s += static_cast<char>('X' + a);
        return s;
    }
    // +1 for the even permutations of (x, y, z), -1 for the odd ones.
    int parity() const { return ((axes[1] - axes[0] + 3) % 3 == 1) ? 1 : -1; }
};

// Right-handed rotation by `angle` radians about axis 0 = x, 1 = y, 2 = z.
template <class T>
Mat3<T> axis_rotation(int axis, T angle) {
    if (axis < 0 || axis > 2) fail("axis_rotation: axis ", axis, " is not 0, 1 or 2");
    const T c = std::cos(angle), s = std::sin(angle);
    const int u = (axis + 1) % 3, v = (axis + 2) % 3;
    Mat3<T> R = Mat3<T>::Zero();
    R(axis, axis) = T(1);
    R(u, u) = c;
    R(u, v) = -s;
    R(v, u) = s;
    R(v, v) = c;
    return R;
}

// R = R_axes0(a0) R_axes1(a1) R_axes2(a2).
template <class T>
Mat3<T> euler_to_matrix(const std::array<T, 3>& angles, const EulerOrder& order) {
    return axis_rotation<T>(order.axes[0], angles[0]) * axis_rotation<T>(order.axes[1], angles[1]) *
           axis_rotation<T>(order.axes[2], angles[2]);
}

// The inverse of euler_to_matrix for a rotation matrix R (see the header comment). Non-finite entries
// are an error.
template <class T>
std::array<T, 3> matrix_to_euler(const Mat3<T>& R, const EulerOrder& order) {
    for (int n = 0; n < 9; ++n)
        if (!std::isfinite(R.data()[n])) fail("matrix_to_euler: the matrix has a non-finite entry (", R.data()[n], ")");
    const int i = order.axes[0], j = order.axes[1], k = order.axes[2];
    const T s = T(order.parity());
    std::array<T, 3> a{};
    a[1] = std::atan2(s * R(i, k), std::hypot(R(i, i), R(i, j)));
    a[0] = std::atan2(-s * R(j, k), R(k, k));
    const Mat3<T> M = (axis_rotation<T>(i, a[0]) * axis_rotation<T>(j, a[1])).transpose() * R;
    const int u = (k + 1) % 3, v = (k + 2) % 3;
    a[2] = std::atan2(M(v, u), M(u, u));
    return a;
}

}  // namespace sparsepose::body
